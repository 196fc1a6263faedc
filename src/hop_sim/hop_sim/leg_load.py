"""The leg behind the emulated drives: the simulator's rigid-body dynamics (hop_sim.dynamics,
the plant of config/sim.yaml) turned by both drives' motor currents and read back through their
encoders, so that `launch/robot.py --emulate` hops through the real CAN path (driver, PDOs, VMC,
planner) as on the robot. No ROS.

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

from hop_sim.calibrate import ground_from_parameters
from hop_sim.dynamics import FlightTruth, PlantState, ScalarDynamics, flight_state
from hop_vmc.config import RobotModel, load_parameters

NODE_NAME = "hop_sim"


class LegLoad:
    def __init__(self, sim_params: Path | str, polarity: Sequence[int], release_delay_s: float = 0.0) -> None:
        v = load_parameters(sim_params, NODE_NAME)
        self.plant = RobotModel.from_parameters(v)
        self.ground = ground_from_parameters(v)
        self.dt_s = float(v["sim.dt_s"])
        self.fall_height_m = float(v["sim.fall_height_m"])
        self.polarity = tuple(int(p) for p in polarity)
        self._dynamics = ScalarDynamics(self.plant, self.ground)
        s = flight_state(self.plant, [self.ground.height_m + float(v["sim.initial_hip_height_m"])],
                         float(v["sim.initial_leg_length_m"])).floats()
        self.state = (s.z_m, s.zd_m_s, s.q1_rad, s.q2_rad, s.qd1_rad_s, s.qd2_rad_s, s.contact, s.anchor_x_m)
        self.current_a = [0.0, 0.0]      # joint frame
        self.released = False
        self.release_delay_s = release_delay_s
        self._enabled = [False, False]
        self._enabled_since_s: float | None = None   # the drives' time when both were first enabled
        self._clock_s: float | None = None   # the drives' time the leg has reached [s]
        self.t_s = 0.0                       # time since the release [s]
        self.truth = FlightTruth()
        # per hop: (true touchdown since the release [s], true rise [m], the drives' clock then [s])
        self.rises: list[tuple[float, float, float]] = []
        self.falls = 0
        self._fallen = False

    @property
    def initial_q_rad(self) -> tuple[float, float]:
        return self.state[2], self.state[3]

    def sample(self, joint: int, t_s: float) -> tuple[float, float]:
        self.advance_to(t_s)
        return (self.state[2], self.state[4]) if joint == 0 else (self.state[3], self.state[5])

    def apply(self, joint: int, current_a: float, enabled: bool) -> None:
        self.current_a[joint] = self.polarity[joint] * current_a
        self._enabled[joint] = enabled
        if all(self._enabled) and self._enabled_since_s is None:
            self._enabled_since_s = self._clock_s

    def advance_to(self, t_s: float) -> None:
        """Move the leg on to the drives' time t_s [s] with the currents held, in steps of at most
        sim.dt_s that end exactly at t_s (a drive samples its encoder at its SYNC, not near it);
        the first call sets the clock."""
        if self._clock_s is None:
            self._clock_s = t_s
        duration = t_s - self._clock_s
        if duration <= 0.0:
            return
        if not self.released:   # let go (from the start of this interval) once the delay is over
            since = self._enabled_since_s
            self.released = since is not None and self._clock_s - since >= self.release_delay_s - 1e-9
        self._clock_s = t_s
        if not self.released:
            return
        steps = max(1, math.ceil(duration / self.dt_s - 1e-9))
        dt = duration / steps
        i1, i2 = self.current_a
        x = self.state
        for k in range(steps):
            x, liftoff, touchdown = self._dynamics.step(x, i1, i2, dt)
            self.t_s += dt
            self.truth.update(self.t_s, x[0], x[6], self._dynamics.normal_force_n, liftoff, touchdown)
            if touchdown and self.truth.touchdown_s == self.t_s and math.isfinite(self.truth.rise_m):
                self.rises.append((self.t_s, self.truth.rise_m, t_s - duration + (k + 1) * dt))
        self.state = x
        hip = x[0] - self.ground.height_m
        fallen = hip < self.fall_height_m or not math.isfinite(hip)
        self.falls += int(fallen and not self._fallen)
        self._fallen = fallen

    def hip_m(self) -> float:
        return self.state[0] - self.ground.height_m

    def plant_state(self) -> PlantState:
        return PlantState(*self.state)
