"""The leg behind the emulated drives (hop_sim.leg_load): the same physics as the simulator node,
held until the operator lets go, sampled exactly at the drives' time, in the drives' sense."""

from __future__ import annotations

import math

import numpy as np
from conftest import CONFIG

from hop_sim.dynamics import ScalarDynamics
from hop_sim.leg_load import LegLoad

PERIOD_S = 0.002


def test_the_trunk_hangs_until_the_drives_have_been_enabled_for_the_release_delay():
    leg = LegLoad(CONFIG / "sim.yaml", (1, -1), release_delay_s=0.1)
    z0 = leg.state[0]
    t = 100.0
    leg.sample(0, t)
    for k in range(1, 200):   # drives disabled: nothing moves
        leg.apply(0, 0.0, False)
        leg.apply(1, 0.0, False)
        leg.sample(0, t + k * PERIOD_S)
    assert leg.state[0] == z0 and not leg.released
    t += 200 * PERIOD_S
    for k in range(49):       # enabled, still held for 0.1 s
        leg.apply(0, 0.0, True)
        leg.apply(1, 0.0, True)
        leg.sample(0, t + k * PERIOD_S)
    assert leg.state[0] == z0 and not leg.released
    for k in range(49, 100):
        leg.sample(0, t + k * PERIOD_S)
    assert leg.released and leg.state[0] < z0   # let go: it falls


def test_the_leg_is_the_simulators_dynamics_sampled_exactly_at_the_drives_time():
    """Sampled at irregular instants, the leg is where the simulator's integrator puts it when it
    steps (at most sim.dt_s) to exactly those instants; currents in the motor's sense x polarity."""
    leg = LegLoad(CONFIG / "sim.yaml", (1, -1))
    reference = ScalarDynamics(leg.plant, leg.ground)
    x = leg.state
    t = 0.0
    leg.sample(0, t)
    leg.apply(0, 2.0, True)
    leg.apply(1, 2.0, True)    # joint 2's polarity -1: -2 A at the joint
    rng = np.random.default_rng(1)
    for _ in range(50):
        dt = float(rng.uniform(0.0005, 0.004))   # a master's late and early SYNCs
        steps = max(1, math.ceil(dt / leg.dt_s - 1e-9))
        for _ in range(steps):
            x, _, _ = reference.step(x, 2.0, -2.0, dt / steps)
        t += dt
        q1, qd1 = leg.sample(0, t)
        q2, qd2 = leg.sample(1, t)   # the same instant: no further step
        # the same to rounding (the interval is a difference of two sums of times here)
        assert np.allclose((q1, q2, qd1, qd2), (x[2], x[3], x[4], x[5]), rtol=1e-9, atol=1e-12)
        leg.apply(0, 2.0, True)
        leg.apply(1, 2.0, True)
