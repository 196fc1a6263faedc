"""The hopping state machine as a transition table."""

import math

import pytest

from hop_height.state_machine import TRANSITIONS, Inputs, MachineState, Phase, StateMachineParams, step

P = StateMachineParams()


def run(samples, state=None):
    state = state or MachineState(Phase.FLIGHT, 0.0)
    phases = []
    for t, length, rate in samples:
        state = step(state, Inputs(t, length, rate), P)
        phases.append(state.phase)
    return state, phases


def phases_of(state, samples):
    """The phase after each of `samples`, Inputs' fields each."""
    phases = []
    for x in samples:
        state = step(state, Inputs(*x), P)
        phases.append(state.phase)
    return phases


def test_every_phase_has_transitions_and_every_target_is_a_phase():
    assert set(TRANSITIONS) == set(Phase)
    assert all(nxt in Phase for rows in TRANSITIONS.values() for _, nxt in rows)


def test_a_full_hop_cycle():
    dt = 0.002
    samples = [(0.1 + i * dt, 0.5, -2.0) for i in range(5)]                   # flight, leg held
    samples += [(0.12, 0.49, -2.0)]                                            # compressed: touchdown
    samples += [(0.122 + i * dt, 0.45 - 0.01 * i, -1.0 + 0.3 * i) for i in range(3)]
    samples += [(0.128 + i * dt, 0.42, 0.005) for i in range(4)]                # slow for the dwell: bottom
    samples += [(0.136, 0.42, 0.2)]                                            # takeoff
    samples += [(0.138 + i * dt, 0.45 + 0.04 * i, 2.0) for i in range(5)]       # extending ...
    samples += [(0.148, 0.596, 3.0), (0.150, 0.59, 3.0)]                       # liftoff, flight
    _, phases = run(samples)
    order = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    assert order == [Phase.FLIGHT, Phase.TOUCHDOWN, Phase.BOTTOM, Phase.TAKEOFF, Phase.LIFTOFF, Phase.FLIGHT]


def test_bottom_is_found_when_the_turning_point_falls_between_samples():
    state = MachineState(Phase.TOUCHDOWN, 0.0)
    state, phases = run([(0.002, 0.4, -0.05), (0.004, 0.39, 0.05)], state)
    assert phases == [Phase.TOUCHDOWN, Phase.BOTTOM]


def test_no_touchdown_right_after_liftoff():
    state = MachineState(Phase.FLIGHT, 1.0)
    state, phases = run([(1.01, 0.45, 0.0)], state)  # leg still swinging 10 ms after liftoff
    assert phases == [Phase.FLIGHT]
    state, phases = run([(1.0 + P.min_flight_s, 0.45, 0.0)], state)
    assert phases == [Phase.TOUCHDOWN]


def test_with_the_leg_short_the_force_ends_a_takeoff_only_if_it_stays_low_for_a_second_sample():
    """Seen on the robot path with the host stalling the loop: the unfiltered estimate dipped
    below the liftoff threshold for one sample 14 ms into a takeoff with the leg at ~0.3 m, and a
    "flight" began in stance. A dip there is no liftoff; a force that stays low (the ground gone
    under a compressed leg) is, a sample later; past the flight length (every liftoff measured on
    the plants: 0.56-0.59 m) one low sample is a liftoff, as before; the length alone is too."""
    low, high = P.liftoff_force_n - 25.0, 200.0
    takeoff = MachineState(Phase.TAKEOFF, 0.0)
    dip = [(0.014, 0.30, 0.3, 200.0, low), (0.016, 0.31, 0.4, 190.0, high), (0.018, 0.32, 0.5, 190.0, high)]
    assert phases_of(takeoff, dip) == [Phase.TAKEOFF] * 3
    gone = [(0.014, 0.30, 0.3, 200.0, low), (0.016, 0.33, 1.0, 120.0, low)]
    assert phases_of(takeoff, gone) == [Phase.TAKEOFF, Phase.LIFTOFF]
    assert step(takeoff, Inputs(0.1, 0.56, 2.5, 30.0, low), P).phase is Phase.LIFTOFF
    assert step(takeoff, Inputs(0.1, 0.56, 2.5, 60.0, P.liftoff_force_n + 5.0), P).phase is Phase.TAKEOFF
    assert step(takeoff, Inputs(0.1, P.liftoff_length_m, 3.0, 60.0, 100.0), P).phase is Phase.LIFTOFF   # length alone


def test_timeouts():
    state, phases = run([(P.touchdown_timeout_s, 0.4, -0.5)], MachineState(Phase.TOUCHDOWN, 0.0))
    assert phases == [Phase.BOTTOM]
    state, phases = run([(P.takeoff_timeout_s, 0.4, 0.0)], MachineState(Phase.TAKEOFF, 0.0))
    assert phases == [Phase.TOUCHDOWN]


def test_non_finite_samples_change_nothing():
    state = MachineState(Phase.TOUCHDOWN, 0.0)
    for bad in (Inputs(0.1, math.nan, 0.0), Inputs(0.1, 0.4, math.inf), Inputs(math.nan, 0.4, 0.0)):
        assert step(state, bad, P) == state


@pytest.mark.parametrize("kwargs", [{"bottom_dwell_s": -1.0}, {"liftoff_length_m": 0.4}, {"min_flight_s": math.nan}])
def test_bad_parameters_are_rejected(kwargs):
    with pytest.raises(ValueError):
        StateMachineParams(**kwargs)
