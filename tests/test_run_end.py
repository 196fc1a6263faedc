"""The run ends in plain words: the planner's phase STOPPED (a driver's fault, a leg that is down)
and what it answers after it. Pure core, synthetic samples."""

import math

import pytest

from hop_height.height_map import load_height_map
from hop_height.planner import PlannerState, planner_step, stop_planning
from hop_height.planner_params import planner_params_from_parameters
from hop_height.sample import Sample
from hop_height.state_machine import Phase

DT_S = 0.002


@pytest.fixture(scope="module")
def params():
    from hop_vmc.config import config_path, load_parameters

    return planner_params_from_parameters(load_parameters(config_path("robot.yaml")), load_height_map())


def _sample(t, force_n, rate_m_s=0.0, leg_m=0.5):
    return Sample(t, leg_m, leg_m, rate_m_s, 0.0, 0.0, force_n, force_n, 0.0)


def _bounces(params, count, flight_s, stance_leg_m=0.3):
    """A leg on the ground that only bounces: flights of flight_s (no hop), each followed by a
    short stance that compresses the leg to stance_leg_m. Returns the planner's outputs and its
    last state."""
    state, outs, t = PlannerState(), [], 0.0
    for _ in range(count):
        for force, rate, n, leg in ((0.0, 0.0, round(flight_s / DT_S), 0.5), (200.0, -0.2, 3, stance_leg_m),
                                    (200.0, 0.1, 2, stance_leg_m), (0.0, 0.1, 1, 0.5)):
            for _ in range(n):
                t += DT_S
                state, out = planner_step(params, state, _sample(t, force, rate, leg))
                outs.append(out)
    return outs, state


def test_a_leg_that_is_down_stops_the_planner_and_it_reports_no_more_hops(params):
    outs, state = _bounces(params, 8, 0.06)   # flights of 60 ms: summits of a few mm
    phases = [o.phase for o in outs if o.phase is not None]
    assert Phase.STOPPED in phases, phases
    assert state.machine.phase is Phase.STOPPED and "the leg is down" in state.stopped_reason
    after = outs[[o.phase for o in outs].index(Phase.STOPPED) + 1:]
    assert after and all(o.phase is None and o.report is None and o.gains is None for o in after)
    reports = [o.report for o in outs if o.report is not None]
    assert len(reports) <= params.down_hops   # the low hops before it, none after


def test_a_leg_that_lies_on_the_ground_uncompressed_stops_the_planner_without_a_thrust(params):
    """Force on the foot but a leg that no stance compresses (lying, pushed, or in the air after a
    cut takeoff): each "bottom" gets the flight VMC, no takeoff, and down_hops of them in a row end
    the run as a leg that is down."""
    outs, state = _bounces(params, 6, 0.06, stance_leg_m=0.5)
    assert state.machine.phase is Phase.STOPPED and "without a compressed leg" in state.stopped_reason
    assert not any(o.phase is Phase.TAKEOFF for o in outs)
    assert all(o.gains is None or o.gains == params.flight_gains for o in outs)
    assert sum("no ground under the foot" in n for o in outs for n in o.notes) == params.down_hops


def test_real_hops_do_not_stop_it(params):
    outs, state = _bounces(params, 6, 0.5)   # flights of 0.5 s: summits of ~0.3 m
    summits = [o.summit_m for o in outs if o.summit_m is not None]
    assert len(summits) >= params.down_hops and min(summits) > params.down_summit_m, summits   # hops were judged
    assert Phase.STOPPED not in [o.phase for o in outs]
    assert state.low_hops == 0


def test_a_stop_from_outside_is_for_good(params):
    state = stop_planning(PlannerState(), 1.0, "the driver latched a fault: EMCY 0x8130")
    assert state.machine.phase is Phase.STOPPED and state.machine.entered_s == 1.0
    again = stop_planning(state, 2.0, "something else")
    assert again.stopped_reason == "the driver latched a fault: EMCY 0x8130"   # the first cause stays
    for k in range(5):
        state, out = planner_step(params, state, _sample(1.0 + k * DT_S, 300.0 if k % 2 else 0.0))
        assert out.phase is None and out.gains is None and out.report is None and out.summit_m is None
    assert state.machine.phase is Phase.STOPPED and math.isfinite(state.machine.entered_s)
