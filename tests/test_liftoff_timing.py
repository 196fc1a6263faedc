"""When the foot left the ground, settled after the liftoff decision (hop_height.liftoff.LiftoffSearch).

Synthetic takeoffs sampled every 2 ms: the trunk decelerates by less than g' while the toe stands
(the last stance force), the unfiltered force estimate ramps down, and once the foot is off the
trunk flies ballistically while the flight VMC pulls the foot up, so the hip's rate relative to the
toe falls away from the ballistic. The planner has to find the moment the stance ended: where the
flight current cut it (mid-interval, as on the real robot, where it arrives when it arrives), or
where the force ran out before that.
"""

import math

import numpy as np
import pytest

from hop_height.height_map import load_height_map
from hop_height.planner import PlannerState, planner_step
from hop_height.planner_params import planner_params_from_parameters
from hop_height.sample import Sample
from hop_height.state_machine import MachineState, Phase
from hop_vmc.vmc import VmcTarget

DT_S = 0.002
T0_S = 1.0
HIP0_M, RATE0_M_S = 0.50, 3.5        # at T0
STANCE_DECEL_M_S2 = 8.0              # the trunk's deceleration in late stance (< g')
RAMP0_N, RAMP_N_PER_S = 60.0, 5000.0  # the unfiltered force estimate at T0 and its fall
FOOT_ACCEL_M_S2 = 250.0              # the foot pulled up by the flight VMC


@pytest.fixture(scope="module")
def params():
    from hop_vmc.config import config_path, load_parameters

    return planner_params_from_parameters(load_parameters(config_path("robot.yaml")), load_height_map())


def _stance(t):
    tau = t - T0_S
    return HIP0_M + RATE0_M_S * tau - 0.5 * STANCE_DECEL_M_S2 * tau * tau, RATE0_M_S - STANCE_DECEL_M_S2 * tau


def _run(params, t_off_s, t_pull_s, rate_noise_m_s=0.0, seed=0, n=20, force_fn=None):
    """The planner through a takeoff whose stance ends at t_off_s (force zero from there, or
    force_fn's) and whose foot is pulled up from t_pull_s (>= t_off_s). Returns its state after n
    samples."""
    g = params.g_up_m_s2
    hip_off, rate_off = _stance(t_off_s)
    rng = np.random.default_rng(seed)

    def truth(t):
        if t <= t_off_s:
            return _stance(t)
        tau = t - t_off_s
        pull = max(0.0, t - t_pull_s)
        return (hip_off + rate_off * tau - 0.5 * g * tau * tau - 0.5 * FOOT_ACCEL_M_S2 * pull * pull,
                rate_off - g * tau - FOOT_ACCEL_M_S2 * pull)

    def force(t):
        return max(0.0, RAMP0_N - RAMP_N_PER_S * (t - T0_S)) if t < t_off_s else 0.0

    state = PlannerState(machine=MachineState(Phase.TAKEOFF, T0_S - 0.1), gains=VmcTarget(0.6, 0.0, 2000.0, 0.0, 100.0,
                                                                                      4.0),
                         prev=None)
    for i in range(n):
        t = T0_S + i * DT_S
        hip, rate = truth(t)
        grid = np.linspace(t - DT_S, t, 41)   # the interval's mean force
        raw = float(np.mean([(force_fn or force)(x) for x in grid]))
        x = Sample(t, hip, hip, rate + rng.normal(0.0, rate_noise_m_s) if rate_noise_m_s else rate, 0.0,
                   0.0, raw, raw)
        state, _ = planner_step(params, state, x)
    return state, _stance


def _decision_s(params):
    """The first sample whose interval's mean force is below liftoff_force_n (the ramp alone)."""
    i = 0
    while RAMP0_N - RAMP_N_PER_S * (i * DT_S - DT_S / 2) >= params.machine.liftoff_force_n:
        i += 1
    return T0_S + i * DT_S


def test_a_stance_cut_by_the_flight_current_mid_interval_is_dated_where_it_ended(params):
    t_cut = _decision_s(params) + 0.0013          # the flight current arrived 1.3 ms after the decision
    state, stance = _run(params, t_cut, t_cut)
    assert state.liftoff_search is None and state.machine.phase is Phase.FLIGHT
    assert state.t_liftoff_s == pytest.approx(t_cut, abs=1e-4)
    hip, rate = stance(state.t_liftoff_s)      # the stance trajectory there (0.1 ms is 0.35 mm of hip)
    assert state.hip_liftoff_m == pytest.approx(hip, abs=2e-5)
    assert state.liftoff_speed_m_s == pytest.approx(rate, abs=0.02)


def test_a_force_that_ran_out_before_the_flight_current_came_dates_the_liftoff(params):
    """The foot left when the force reached zero, 4 ms before the flight VMC pulled it: the drop of
    the rate comes late, the force ramp says when."""
    t_zero = T0_S + RAMP0_N / RAMP_N_PER_S
    state, stance = _run(params, t_zero, t_zero + 0.004)
    assert state.t_liftoff_s == pytest.approx(t_zero, abs=2e-4)
    assert state.hip_liftoff_m == pytest.approx(stance(t_zero)[0], abs=1e-3)


def test_without_a_drop_of_the_rate_the_liftoff_is_where_the_force_ran_out_at_most_a_period_late(params):
    t_decided = _decision_s(params)
    state, _ = _run(params, t_decided + 0.001, math.inf)   # nothing pulls the foot up
    assert state.liftoff_search is None                    # settled after liftoff_search_s
    assert t_decided <= state.t_liftoff_s <= t_decided + DT_S + 1e-9


def _bouncing(t_last_s, flight_level_n):
    """MuJoCo's ball foot on its way off: in the stance's last 8 ms it leaves and comes back twice
    (touches of 2.5 ms every 4) while the leg still pushes (the ramp, from 50 N), the last touch
    ending at t_last_s; once off, the estimate reads the joint friction the model lacks."""
    def force(t):
        if t >= t_last_s:
            return flight_level_n
        ramp = max(0.0, 50.0 - RAMP_N_PER_S * (t - t_last_s + 0.008))
        return ramp if t < t_last_s - 0.008 or (t_last_s - t) % 0.004 < 0.0025 else 0.0
    return force


@pytest.mark.parametrize("t_last_ms", [8.3, 9.1, 9.9, 10.7])
def test_a_foot_that_bounces_off_is_dated_at_its_last_touch(params, t_last_ms):
    """Where the force rose again on its way down, the liftoff is dated in the last interval the
    foot touched in, or early in the next: within one interval (the standard error half of one),
    where a line through the last values, which the bounces bend, dated it 3-7 ms off. Where the
    bounces fall in phase with the sampling and no value rises (9.1 ms), nothing says the foot
    bounced: the line dates it, 2.8 ms late. The foot hovers until the flight VMC pulls it, 3 ms
    after its last touch."""
    from dataclasses import replace

    from hop_height.flight_arc import liftoff_time_std_s

    t_last = T0_S + t_last_ms / 1000.0
    state, _ = _run(params, t_last, t_last + 0.003, force_fn=_bouncing(t_last, 8.0))
    line, _ = _run(replace(params, chatter_margin_n=1000.0), t_last, t_last + 0.003,
                   force_fn=_bouncing(t_last, 8.0))
    print(f"last touch {t_last:.4f}, dated {state.t_liftoff_s:.4f}, by the line {line.t_liftoff_s:.4f}")
    assert line.liftoff.touch_interval_s == 0.0
    if t_last_ms == 9.1:
        assert state.liftoff.touch_interval_s == 0.0 and state.t_liftoff_s == line.t_liftoff_s
        return
    assert state.liftoff.touch_interval_s == pytest.approx(DT_S)
    assert abs(state.t_liftoff_s - t_last) <= DT_S
    assert abs(line.t_liftoff_s - t_last) >= 2.5e-3
    assert liftoff_time_std_s(state.liftoff, params.chatter_margin_n) == pytest.approx(DT_S / 2.0)


def test_the_rate_drop_is_found_through_velocity_noise(params):
    """0.03 m/s of noise on the hip's rate (0.05 rad/s on each joint): the liftoff still within
    0.3 ms in most takeoffs and never off by a sample."""
    t_cut = _decision_s(params) + 0.0007
    errors = [abs(_run(params, t_cut, t_cut, 0.03, seed)[0].t_liftoff_s - t_cut) for seed in range(20)]
    print("liftoff error [ms]:", np.round(np.array(errors) * 1e3, 2))
    assert np.median(errors) < 3e-4
    assert max(errors) < 1e-3


def test_the_liftoff_search_parameters_are_checked(params):
    from dataclasses import replace

    for bad in ({"liftoff_rate_drop_m_s": 0.0}, {"liftoff_search_s": -1.0}, {"liftoff_fit_samples": 1},
                {"liftoff_rate_drop_m_s": math.nan}):
        with pytest.raises(ValueError, match="liftoff_"):
            replace(params, **bad)


def test_a_landing_that_taught_the_link_scale_dates_its_liftoff_again_with_it(params):
    """The force values up to the decision read 10 N low at the link scale they were estimated at
    (their links' part is -10 N, links that are not there): the force seems to run out 2 ms before
    the flight current cut the stance. With the scale the flight then taught (0), the ramp runs
    out after the cut, and the liftoff is the cut."""
    from hop_height.liftoff import LiftoffSearch, date_liftoff

    mids = [0.991, 0.993, 0.995, 0.997, 0.999]
    ramp = [RAMP_N_PER_S * (1.003 - t) for t in mids]            # true force: zero at 1.003
    window = tuple((t, f - 10.0, -10.0) for t, f in zip(mids, ramp))
    stance = tuple(Sample(t, 0.55, 0.55 + 3.4 * (t - 1.0), 3.4, 0.0) for t in (0.998, 1.000, 1.002))
    search = LiftoffSearch(1.000, window, 1.0, stance)
    t_cut = 1.0015
    # 10 N low: 2 ms early
    assert date_liftoff(params.liftoff_rule, search, t_cut, 1.0).t_s == pytest.approx(1.001, abs=1e-9)
    again = date_liftoff(params.liftoff_rule, search, t_cut, 0.0)
    assert again.t_s == pytest.approx(t_cut) and again.hip_m == pytest.approx(0.55 + 3.4 * 0.0015)
