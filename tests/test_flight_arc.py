"""The COM's ballistic arc as the summit estimate (hop_height/flight_arc.py): exact on a synthetic
flight whose leg moves on the trunk (the trunk's own arc is not), blind to a liftoff dated late
along the arc, a standard error that matches the scatter timing noise gives, the rail's friction
recovered from noisy flights, and on the rigid-body leg the true rise from the physical liftoff
and touchdown where the trunk's own arc misses it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from one_hop import one_hop

from hop_height.flight_arc import ArcEnd, RailFilter, RailParams, arc_summit, rail_of_hop, rail_update

G = 9.81


def _flight(z_lo: float, c_lo: float, v_com: float, c_td: float, z_td: float, a: float) -> float:
    """The flight time of a COM that leaves zc = z_lo + c_lo at v_com and lands at z_td + c_td."""
    rise = v_com ** 2 / (2.0 * (G + a))
    fall = z_lo + c_lo + rise - (z_td + c_td)
    return v_com / (G + a) + math.sqrt(2.0 * fall / (G - a))


def test_the_com_arc_gives_the_trunks_rise_where_the_trunks_arc_does_not():
    # the leg (COM 45 mm below the hip at liftoff) pulled up in flight (30 mm at the apex), let down
    # to 40 mm for the touchdown; the trunk lands 20 mm lower than it left
    z_lo, c_lo, c_apex, c_td, z_td, v, a = 0.60, -0.045, -0.030, -0.040, 0.58, 3.1, 1.2
    t = _flight(z_lo, c_lo, v, c_td, z_td, a)
    true_rise = (z_lo + c_lo + v ** 2 / (2.0 * (G + a)) - c_apex) - z_lo
    rise, std = arc_summit(ArcEnd(0.0, z_lo, c_lo, 3e-4), ArcEnd(t, z_td, c_td, 3e-4), c_apex, G, a)
    assert rise == pytest.approx(true_rise, abs=1e-9)
    assert 0.0 < std < 0.003
    trunk, _ = arc_summit(ArcEnd(0.0, z_lo, 0.0, 3e-4), ArcEnd(t, z_td, 0.0, 3e-4), 0.0, G, a)
    assert abs(trunk - true_rise) > 0.004   # the 'asymmetric' estimate, with no COM below the hip


def test_a_liftoff_dated_late_along_the_arc_gives_the_same_apex():
    """The foot hovering after the force ran out: a liftoff dated 3 ms late, where the COM is
    already on its arc and the toe still on the ground, finds the same apex above the ground."""
    z_lo, c, v, a = 0.60, -0.045, 3.1, 1.2
    t = _flight(z_lo, c, v, c, z_lo, a)
    rise, _ = arc_summit(ArcEnd(0.0, z_lo, c, 3e-4), ArcEnd(t, z_lo, c, 3e-4), c, G, a)
    late = 0.003
    z_late = z_lo + v * late - 0.5 * (G + a) * late ** 2   # the leg held: the trunk moves as the COM
    rise_late, _ = arc_summit(ArcEnd(late, z_late, c, 3e-4), ArcEnd(t, z_lo, c, 3e-4), c, G, a)
    assert z_late + rise_late == pytest.approx(z_lo + rise, abs=1e-9)


def test_the_standard_error_is_the_scatter_the_timing_noise_gives():
    rng = np.random.default_rng(3)
    z, c, v, a, sigma = 0.60, -0.045, 3.1, 1.2, 0.5e-3
    t = _flight(z, c, v, c, z, a)
    _, std = arc_summit(ArcEnd(0.0, z, c, sigma), ArcEnd(t, z, c, sigma), c, G, a)
    rises = [arc_summit(ArcEnd(e0, z, c, sigma), ArcEnd(t + e1, z, c, sigma), c, G, a)[0]
             for e0, e1 in rng.normal(0.0, sigma, (4000, 2))]
    assert np.std(rises) == pytest.approx(std, rel=0.1)


def test_a_liftoff_dated_off_counts_from_higher_up_the_stance_and_its_error_says_so():
    """The planner's liftoff height is the stance sample's, carried to the dated time at its rate:
    a liftoff dated e late counts the rise from v e higher, so the rise's error is -v e (3.1 mm per
    ms here), not the flight time's -dh/dT e (1.6 mm per ms); the standard error holds the first."""
    rng = np.random.default_rng(5)
    z, c, v, a, sigma = 0.60, -0.045, 3.1, 1.2, 1e-3
    t = _flight(z, c, v, c, z, a)
    rise, std = arc_summit(ArcEnd(0.0, z, c, sigma, v), ArcEnd(t, z, c, 1e-9), c, G, a)
    _, flight_only = arc_summit(ArcEnd(0.0, z, c, sigma), ArcEnd(t, z, c, 1e-9), c, G, a)
    errors = np.array([arc_summit(ArcEnd(e, z + v * e, c, sigma, v), ArcEnd(t, z, c, 1e-9), c, G, a)[0] - rise
                       for e in rng.normal(0.0, sigma, 2000)])
    assert np.std(errors) == pytest.approx(std, rel=0.1)
    assert std == pytest.approx(v * sigma, rel=0.05) and flight_only < 0.6 * std


def test_a_liftoff_where_the_force_ran_out_is_as_uncertain_as_that_line():
    """Dated by the force's line (before the rate's clock, which waits for the flight current): its
    time's standard deviation is the fit's: the scatter of the zero over noisy ramps (3 N of noise
    on 5 values falling by 10 N each, the zero 1.5 ms past the last: ~0.6 ms), not the 5 ms by
    which the two clocks differ here."""
    from hop_height.flight_arc import liftoff_time_std_s
    from hop_height.liftoff import LiftoffRule, LiftoffSearch, date_liftoff
    from hop_height.sample import Sample

    rule, rng = LiftoffRule(11.0, 0.2, 0.012, 5), np.random.default_rng(11)
    stance = tuple(Sample(t, 0.57, 0.57, 3.0, 3.0) for t in (0.998, 1.000))
    mids = 0.991 + 0.002 * np.arange(5)
    zeros, stds = [], []
    for _ in range(2000):
        window = tuple((t, 5000.0 * (1.0005 - t) + rng.normal(0.0, 3.0), 0.0) for t in mids)
        lo = date_liftoff(rule, LiftoffSearch(1.000, window, 1.0, stance), 1.0055, 1.0)
        assert lo.t_s == lo.t_force_s
        zeros.append(lo.t_s)
        stds.append(liftoff_time_std_s(lo, math.inf))
    print(f"zero's scatter {np.std(zeros) * 1e3:.3f} ms, reported {np.mean(stds) * 1e3:.3f} ms")
    assert np.mean(zeros) == pytest.approx(1.0005, abs=1e-4)
    assert np.mean(stds) == pytest.approx(np.std(zeros), rel=0.15)
    assert 4e-4 < np.std(zeros) < 8e-4


def test_the_rail_filter_recovers_a_known_friction_from_noisy_flights():
    """Flights at a = 1.6 m/s^2 (a rail 35 % stiffer than the prior's 1.19), each end dated with
    0.3 ms of noise, heights at the encoder's step (4 um at the hip), the COM's liftoff speed with
    0.01 m/s of noise: the filter gets a within 0.1 m/s^2, and inside three of its own deviations."""
    a_true, prior = 1.6, RailParams(1.19, 0.6, 0.02, 0.01)
    assert rail_of_hop(_flight(0.6, -0.045, 3.0, -0.04, 0.58, a_true), 3.0, 0.6 - 0.045 - 0.58 + 0.04, G) == \
        pytest.approx(a_true, abs=1e-9)
    rng = np.random.default_rng(7)
    state = RailFilter.initial(prior)
    step = 4e-6
    for v in rng.uniform(2.6, 3.6, 30):
        t = _flight(0.6, -0.045, v, -0.04, 0.58, a_true)
        e0, e1 = rng.normal(0.0, 3e-4, 2)
        lo = ArcEnd(e0, round(0.6 / step) * step, -0.045, 3e-4)
        td = ArcEnd(t + e1, round(0.58 / step) * step, -0.04, 3e-4)
        state = rail_update(prior, state, lo, td, v + rng.normal(0.0, 0.01), G)
    print(f"a {state.a_m_s2:.3f} +- {state.std_m_s2:.3f} (true {a_true})")
    assert abs(state.a_m_s2 - a_true) < 0.1
    assert abs(state.a_m_s2 - a_true) < 3.0 * state.std_m_s2


@pytest.mark.parametrize("k,h_b", [(1100.0, 0.30), (2000.0, 0.32)])
def test_on_the_rigid_body_leg_the_com_arc_is_the_trunks_true_rise(robot_model, k, h_b):
    """With the physical liftoff and touchdown (no dating error): the COM's arc through the two
    ends gives the trunk's true rise within 0.3 mm; the trunk's own arc misses it by over 1 mm, the
    leg having moved on the trunk in flight."""
    from hop_height.flight_arc import ComTerms, com_offset_m

    terms = ComTerms.of(robot_model)
    hop = one_hop(robot_model, k, h_b)
    (t_lo, z_lo, hip_lo, q_lo), (t_td, _, hip_td, q_td), path, apex = hop
    g, a = robot_model.gravity_m_s2, robot_model.rail_friction_n / robot_model.total_mass_kg
    c_lo, c_td = (com_offset_m(terms, 1.0, *q)[0] for q in (q_lo, q_td))
    rise_c, _ = arc_summit(ArcEnd(t_lo, hip_lo, c_lo, 0.0), ArcEnd(t_td, hip_td, c_td, 0.0), 0.0, g, a)
    t_apex = t_lo + math.sqrt(2.0 * rise_c / (g + a))
    q_apex = min(path, key=lambda p: abs(p[0] - t_apex))[1]
    rise, _ = arc_summit(ArcEnd(t_lo, hip_lo, c_lo, 0.0), ArcEnd(t_td, hip_td, c_td, 0.0),
                         com_offset_m(terms, 1.0, *q_apex)[0], g, a)
    trunk, _ = arc_summit(ArcEnd(t_lo, hip_lo, 0.0, 0.0), ArcEnd(t_td, hip_td, 0.0, 0.0), 0.0, g, a)
    print(f"true {apex - z_lo:.4f} m, COM arc {rise:.4f}, trunk arc {trunk:.4f}")
    assert rise == pytest.approx(apex - z_lo, abs=3e-4)
    assert abs(trunk - (apex - z_lo)) > 1e-3


def test_a_foot_that_came_back_makes_the_liftoff_uncertain():
    """The unfiltered force rising again on its way down (MuJoCo's ball foot: it leaves and comes
    back while the leg still pushes) widens the liftoff's standard deviation to half the time since
    the rise; a force that falls steadily leaves it at what the two clocks say."""
    from hop_height.flight_arc import liftoff_time_std_s
    from hop_height.liftoff import Liftoff, LiftoffSearch
    from hop_height.sample import Sample

    stance = (Sample(0.998, 0.57, 0.57, 3.0, 3.0), Sample(1.000, 0.576, 0.576, 3.0, 3.0))

    def liftoff(forces):   # dated by the rate's drop, the force's line 0.2 ms later
        window = tuple((0.991 + 0.002 * i, f, 0.0) for i, f in enumerate(forces))
        search = LiftoffSearch(1.000, window, 1.0, stance)
        return Liftoff(1.0005, 0.577, 3.0, search, 1.0005, 1.0007, stance[-1])

    steady = liftoff_time_std_s(liftoff((50.0, 40.0, 30.0, 20.0, 10.0)), 10.0)
    assert steady == pytest.approx(1e-4)
    chatter = liftoff_time_std_s(liftoff((50.0, 25.0, 37.0, 22.0, 8.0)), 10.0)
    assert chatter == pytest.approx((1.0005 - 0.993) / 2.0)
    assert liftoff_time_std_s(liftoff((50.0, 25.0, 37.0, 22.0, 8.0)), 20.0) == pytest.approx(1e-4)
