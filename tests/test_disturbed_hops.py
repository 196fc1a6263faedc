"""A late or lost cycle degrades a hop gracefully (issue 26, item 4): the hop is flagged in
/hop/hop_report's `disturbed` and not learned from, and a bottom deeper than the height map knows
gets no clipped-extreme thrust. The closed loop offline (hop_sim.closed_loop) with stalls: windows
in which the controller gets no sample and the plant goes on with the last set point held."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hop_height.contact import ContactParams
from hop_height.height_map import load_height_map, solve_stiffness
from hop_height.planner import PlannerState, planner_step
from hop_height.planner_params import planner_params_from_parameters
from hop_height.report import HOP_REPORT_FIELDS
from hop_height.sample import Sample
from hop_height.state_machine import MachineState, Phase
from hop_sim.closed_loop import run_closed_loop, true_rise_before
from hop_sim.dynamics import GroundParams
from hop_vmc.config import RobotModel, config_path, load_parameters

DISTURBED = HOP_REPORT_FIELDS.index("disturbed")


@pytest.fixture(scope="module")
def setup():
    robot = load_parameters(config_path("robot.yaml"))
    model = RobotModel.from_parameters(robot)
    return model, planner_params_from_parameters(robot, load_height_map())


def _hops(trace):
    return [(dict(zip(HOP_REPORT_FIELDS, r)), t) for r, t in zip(trace.reports, trace.report_t_s)]


def test_a_stall_in_a_stance_flags_that_hop_and_it_is_not_learned_from(setup):
    model, params = setup
    quiet = run_closed_loop(model, model, params, GroundParams(), 7.0, contact=ContactParams(60.0))
    hops = _hops(quiet)
    assert len(hops) >= 6 and all(h["disturbed"] == 0.0 for h, _ in hops)
    # a 12 ms stall (six periods, the set point held) at the 4th hop's bottom
    bottom_s = hops[3][0]["t_bottom_s"]
    stalled = run_closed_loop(model, model, params, GroundParams(), 7.0, contact=ContactParams(60.0),
                              stalls=[(bottom_s - 0.004, 0.012)])
    flags = [h["disturbed"] for h, _ in _hops(stalled)]
    assert flags[:3] == [0.0, 0.0, 0.0]
    assert flags[3] == 1.0 and flags[4] == 1.0, flags   # the stalled hop, and the one that landed from it
    assert sum(flags) == 2.0, flags
    # the map's adaptation (rls) is what it was after the hop before: the disturbed hops taught nothing
    assert stalled.adaptations[4] == stalled.adaptations[3] == stalled.adaptations[2]
    assert stalled.adaptations[5] != stalled.adaptations[4]   # the next, undisturbed hop does


def test_short_jitter_is_no_disturbance(setup):
    """A SYNC or two late (4-8 ms between samples) is what a loaded machine does every second:
    below planner.disturbed_gap_s (10 ms) it is a normal hop."""
    model, params = setup
    trace = run_closed_loop(model, model, params, GroundParams(), 4.0, contact=ContactParams(60.0),
                            stalls=[(t, 0.006) for t in np.arange(0.5, 4.0, 0.3)])
    hops = _hops(trace)
    assert len(hops) >= 4 and all(h["disturbed"] == 0.0 for h, _ in hops)


def test_a_bottom_below_the_map_gets_the_energy_of_its_edge_not_k_min(setup):
    """A leg that sagged (its drives held zero) to h_B = 0.15 m: the quadratic extrapolated there
    asked for k_min and the spring, compressed that far, threw the trunk 1.9 m on the wall-clock
    leg. The planner stores at h_B what the map's stiffness stores at the domain's edge."""
    model, params = setup
    lo, _ = params.height_map.h_b_range_m
    x = Sample(0.1, 0.3, 0.15, 0.0, 0.0)
    state = PlannerState(target_m=0.45, machine=MachineState(Phase.TOUCHDOWN, 0.0, slow_since_s=0.0),
                         gains=params.flight_gains, h_b_m=0.15)
    for k in range(200):
        state, out = planner_step(params, state, dataclasses.replace(x, t_s=0.1 + 0.002 * k))
        if out.phase is Phase.BOTTOM:
            break
    assert out.phase is Phase.BOTTOM
    edge = solve_stiffness(params.height_map, state.goal_m, lo, params.k_min_n_per_m, params.k_max_n_per_m)
    l_to = params.takeoff_length_m
    assert out.gains.k_length_n_per_m * (l_to - 0.15) ** 2 == pytest.approx(edge.k_n_per_m * (l_to - lo) ** 2)
    assert out.gains.k_length_n_per_m < params.k_min_n_per_m
    assert any("below the map's domain" in n for n in out.notes)


def test_the_sagged_leg_hops_lower_not_higher_and_the_hop_is_flagged(setup):
    """In the closed loop: an 80 ms stall across a touchdown (the flight's set point held into the
    stance) lets the leg sag to a bottom of ~0.17 m, below the map's domain. With k_min from the
    extrapolated map that hop rose 0.81 m for a 0.5 m target (measured here with the fallback
    off); with the edge's energy it stays within 15 % of the target, and it is flagged."""
    model, params = setup
    quiet = run_closed_loop(model, model, params, GroundParams(), 7.0, contact=ContactParams(60.0))
    td = _hops(quiet)[2][0]["t_touchdown_s"]
    stalled = run_closed_loop(model, model, params, GroundParams(), 7.0, contact=ContactParams(60.0),
                              stalls=[(td - 0.01, 0.08)])
    hops = _hops(stalled)
    lo, _ = params.height_map.h_b_range_m
    sagged = [(h, t) for h, t in hops if h["h_b_m"] < lo]
    after = hops[hops.index(sagged[0]) + 1][0] if sagged else {}
    assert after.get("disturbed") == 1.0   # it landed from the sagged one
    assert len(sagged) == 1
    h, t = sagged[0]
    assert h["disturbed"] == 1.0 and h["k_n_per_m"] < params.k_min_n_per_m
    assert abs(true_rise_before(stalled, t) - 0.5) < 0.15 * 0.5
    assert max(true_rise_before(stalled, t) for _, t in hops) < 1.15 * 0.5


@pytest.mark.parametrize("h_b_m,takes_off", [(0.30, True), (0.69, False)])
def test_a_bottom_whose_leg_was_never_compressed_is_no_stance_and_gets_no_takeoff(setup, h_b_m, takes_off):
    """Seen on the wall-clock leg after a stall in a takeoff: the leg's push back read as a
    touchdown, the rising trunk as the bottom at h_B 0.70 m, and a clipped 3000 N/m takeoff spring
    drove the leg into its joint limit in the air. A bottom not below the flight length by the
    touchdown compression has no ground under the foot: the flight VMC stays on, no thrust."""
    model, params = setup
    rising = Sample(0.1, h_b_m, h_b_m, 0.5, 0.5, contact_force_n=200.0, contact_force_raw_n=200.0)
    state = PlannerState(target_m=0.45, machine=MachineState(Phase.TOUCHDOWN, 0.0), gains=params.flight_gains,
                         h_b_m=h_b_m)
    state, out = planner_step(params, state, rising)
    if takes_off:
        assert out.phase is Phase.BOTTOM and out.gains.leg_length_m == params.takeoff_length_m
    else:
        assert out.phase is Phase.FLIGHT and state.machine.phase is Phase.FLIGHT
        assert out.gains == params.flight_gains
        assert any("no ground under the foot" in n for n in out.notes), out.notes
        # and the next genuine contact is a touchdown again, after the shortest flight
        later = dataclasses.replace(rising, t_s=0.1 + params.machine.min_flight_s + 0.01, trunk_rate_m_s=-1.0)
        state, out = planner_step(params, state, later)
        assert out.phase is Phase.TOUCHDOWN
