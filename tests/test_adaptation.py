"""Online adaptation of the height map (hop_height/adaptation.py) and its place in the planner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hop_height.adaptation import RlsParams, RlsState, rls_goal_m, rls_update


def test_rls_converges_on_a_plant_with_a_known_scale_and_offset():
    """Hops whose height is 1.08 f + 0.03 (with 5 mm of noise) at two alternating predictions:
    RLS finds a and b, and asking the map for rls_goal_m hits the target."""
    params = RlsParams(forgetting=0.95)
    rng = np.random.default_rng(4)
    s = RlsState()
    for i in range(60):
        f = 0.35 if (i // 5) % 2 else 0.6
        s = rls_update(params, s, f, 1.08 * f + 0.03 + rng.normal(0.0, 0.005))
    assert s.a == pytest.approx(1.08, abs=0.03) and s.b == pytest.approx(0.03, abs=0.015)
    goal = rls_goal_m(params, s, 0.5)
    assert 1.08 * goal + 0.03 == pytest.approx(0.5, abs=0.01)


def test_rls_learns_a_slope_in_the_bottom_height():
    """A soft ground: the map's error grows with the leg's compression, h = 0.92 f + 0.03 - 0.5
    (h_B - 0.31). Hops at two targets, the bottom set by the landing before (from a high hop it is
    lower), so the first hop after each change has the other target's bottom: RLS finds the slope,
    and the goal it asks for hits the target at a bottom height it has not seen; without the slope
    (its prior 0) the same hops leave that target several times further off."""
    rng = np.random.default_rng(7)

    def plant(f, h_b):
        return 0.92 * f + 0.03 - 0.5 * (h_b - 0.31)

    def learn(params):
        s, last_h = RlsState(), 0.5
        for i in range(40):
            f = 0.35 if (i // 4) % 2 else 0.65
            h_b = 0.31 - 0.17 * (last_h - 0.5) + rng.normal(0.0, 0.003)
            last_h = plant(f, h_b) + rng.normal(0.0, 0.002)
            s = rls_update(params, s, f, last_h, h_b)
        return s

    with_slope = learn(RlsParams(h_b_slope_std=0.5))
    assert with_slope.c == pytest.approx(-0.5, abs=0.15)
    h_b = 0.30                      # a bottom between the two seen
    miss = abs(plant(rls_goal_m(RlsParams(), with_slope, 0.5, h_b), h_b) - 0.5)
    without = learn(RlsParams(h_b_slope_std=0.0))
    assert without.c == 0.0 and without.p[8] == 0.0
    miss_without = abs(plant(rls_goal_m(RlsParams(h_b_slope_std=0.0), without, 0.5, h_b), h_b) - 0.5)
    assert miss < 0.003 and miss_without > 2 * miss
    # and h_B not known: the reference, not a skipped hop
    assert rls_update(RlsParams(), RlsState(), 0.5, 0.55, math.inf).b != 0.0


def test_rls_holds_its_gain_within_the_prior_at_one_target():
    """Many hops at one prediction (one direction unexcited) with forgetting: P does not wind up
    beyond its prior, so a later change of target meets a bounded gain."""
    params = RlsParams(forgetting=0.8)
    s = RlsState()
    for _ in range(200):
        s = rls_update(params, s, 0.5, 0.52)
    p0_aa, _, p0_bb = params.prior()
    eps = 1e-9 * p0_bb
    assert s.p_aa <= p0_aa + eps and s.p_bb <= p0_bb + eps and abs(s.p_ab) <= math.sqrt(s.p_aa * s.p_bb) + eps
    # the whole of P within the prior: P0 - P positive semi-definite
    p0 = np.diag(params.prior_diagonal())
    assert np.linalg.eigvalsh(p0 - np.asarray(s.p).reshape(3, 3)).min() >= -1e-6 * p0_bb
    assert s.predict(0.5) == pytest.approx(0.52, abs=1e-3)


def test_rls_ignores_what_is_not_a_number_and_refuses_bad_parameters():
    s = rls_update(RlsParams(), RlsState(), math.nan, 0.5)
    assert (s.a, s.b) == (1.0, 0.0)
    for bad in ({"forgetting": 0.0}, {"forgetting": 1.5}, {"noise_m": 0.0}, {"min_scale": 1.2}):
        with pytest.raises(ValueError):
            RlsParams(**bad)


def test_in_the_closed_loop_rls_learns_the_mismatched_plant():
    """sim.yaml's plant (the map misses by ~80 mm) under planner.adaptation rls: from the 2nd hop at
    0.5 m the hops are within 2 cm, and the planner's state carries a scale above 1."""
    from hop_height.contact import ContactParams
    from hop_height.height_map import load_height_map
    from hop_height.planner_params import planner_params_from_parameters
    from hop_sim.calibrate import ground_from_parameters
    from hop_sim.closed_loop import run_closed_loop, true_rise_before
    from hop_vmc.config import RobotModel, config_path, load_parameters

    robot = load_parameters(config_path("robot.yaml"))
    sim = load_parameters(config_path("sim.yaml"))
    params = planner_params_from_parameters({**robot, "planner.adaptation": "rls"}, load_height_map())
    assert params.adaptation == "rls"
    trace = run_closed_loop(RobotModel.from_parameters(sim), RobotModel.from_parameters(robot), params,
                            ground_from_parameters(sim), 8.0, target_schedule=[(0.0, 0.5)], contact=ContactParams(60.0))
    errors = [true_rise_before(trace, t) - 0.5 for t in trace.report_t_s]
    print("rls at 0.5 m:", [f"{1000 * e:+.0f} mm" for e in errors])
    assert abs(errors[0]) > 0.05                      # the map alone misses
    assert all(abs(e) < 0.02 for e in errors[1:])
    assert trace.reports[-1][10] > 0.05               # correction_m: the map was asked for more


def test_an_unknown_adaptation_is_refused():
    from hop_height.height_map import load_height_map
    from hop_height.planner_params import planner_params_from_parameters
    from hop_vmc.config import ConfigError, config_path, load_parameters

    with pytest.raises(ConfigError, match="adaptation"):
        planner_params_from_parameters({**load_parameters(config_path("robot.yaml")), "planner.adaptation": "magic"},
                                       load_height_map())


def _touchdown_after(params, rise_by_flight_m: float, rise_by_speed_m: float, adaptation: str = "relative",
                     outliers_in_row: int = 0):
    """One flight that ends in a touchdown: its time says rise_by_flight_m, the liftoff speed
    rise_by_speed_m (the foot lands as high as it took off). The planner's state afterwards."""
    from dataclasses import replace

    from hop_height.planner import PlannerState, planner_step
    from hop_height.sample import Sample
    from hop_height.state_machine import MachineState, Phase

    params = replace(params, adaptation=adaptation)
    g_up, g_down = params.g_up_m_s2, params.g_down_m_s2
    flight_s = math.sqrt(2 * rise_by_flight_m / g_up) + math.sqrt(2 * rise_by_flight_m / g_down)
    t0, hip = 10.0, 0.6
    state = PlannerState(machine=MachineState(Phase.FLIGHT, t0), target_m=0.5, t_liftoff_s=t0, hip_liftoff_m=hip,
                         liftoff_speed_m_s=math.sqrt(2 * g_up * rise_by_speed_m), takeoff_target_m=0.5,
                         last_target_m=0.5, predicted_m=0.5, gains=params.flight_gains, h_b_m=0.3,
                         outliers_in_row=outliers_in_row)
    t1 = t0 + flight_s
    before = Sample(t1 - 0.002, hip, hip, 0.0, 0.0, 0.0, 0.0, 0.0)
    state = replace(state, prev=before)
    # the impact: force well over the touchdown threshold, the leg no longer moving
    state, out = planner_step(params, state, Sample(t1, hip, hip, 0.0, 0.0, 0.0, 500.0, 500.0))
    assert out.report is not None
    return state, out


def test_a_flight_that_does_not_fit_its_liftoff_speed_is_not_learned_from(robot_model):
    """Off a stool or onto one the flight time lies about the summit; the liftoff speed does not.
    A hop 50 mm short that both agree on is learned from; the same flight after a liftoff far too
    fast for it (the ground went away) is reported but not learned from, with a note."""
    from hop_height.height_map import load_height_map
    from hop_height.planner_params import planner_params_from_parameters
    from hop_vmc.config import config_path, load_parameters

    params = planner_params_from_parameters(load_parameters(config_path("robot.yaml")), load_height_map())
    assert params.flight_check_ratio == pytest.approx(0.3)
    consistent, out = _touchdown_after(params, 0.45, 0.47)
    assert out.report[2] == pytest.approx(0.45, abs=0.003)
    assert consistent.correction_ratio == pytest.approx(params.correction_gain * 0.05 / 0.5, abs=0.01)
    assert not any("ground moved" in n for n in out.notes)
    for speed_rise in (0.9, 0.2):   # the ground fell away / came up under the foot
        moved, out = _touchdown_after(params, 0.45, speed_rise)
        assert moved.correction_ratio == 0.0 and moved.hops == 1
        assert any("ground moved" in n for n in out.notes), out.notes
        rls, _ = _touchdown_after(params, 0.45, speed_rise, adaptation="rls")
        assert rls.rls == type(rls.rls)()     # RLS untouched too
    learned_rls, _ = _touchdown_after(params, 0.45, 0.47, adaptation="rls")
    assert learned_rls.rls != type(learned_rls.rls)()
    from dataclasses import replace
    off, out = _touchdown_after(replace(params, flight_check_ratio=0.0), 0.45, 0.9)
    assert off.correction_ratio != 0.0 and not any("ground moved" in n for n in out.notes)
    with pytest.raises(ValueError, match="flight_check_ratio"):
        replace(params, flight_check_ratio=-1.0)


@pytest.mark.parametrize("adaptation", ["relative", "rls"])
def test_only_the_first_outlier_in_a_row_is_not_learned_from(robot_model, adaptation):
    """A hop 0.2 m short at an unchanged target (outlier_m 0.1): the first such hop is taken for
    a ground that moved and not learned from; the next one in a row is the plant, and is. (Before,
    rls skipped every outlier: after one bad hop had taught it wrong, a leg hopping 0.15 m short
    stayed there, seen on the emulated robot path.)"""
    from hop_height.height_map import load_height_map
    from hop_height.planner_params import planner_params_from_parameters
    from hop_vmc.config import config_path, load_parameters

    params = planner_params_from_parameters(load_parameters(config_path("robot.yaml")), load_height_map())
    assert params.outlier_m == pytest.approx(0.1)
    first, out = _touchdown_after(params, 0.3, 0.3, adaptation)
    assert first.outliers_in_row == 1 and any("outlier" in n for n in out.notes), out.notes
    assert first.correction_ratio == 0.0 and first.rls == type(first.rls)()
    second, out = _touchdown_after(params, 0.3, 0.3, adaptation, outliers_in_row=1)
    assert second.outliers_in_row == 2 and not any("outlier" in n for n in out.notes), out.notes
    if adaptation == "rls":
        assert second.rls != type(second.rls)()
    else:
        assert second.correction_ratio == pytest.approx(params.correction_gain * 0.2 / 0.5, abs=0.01)
