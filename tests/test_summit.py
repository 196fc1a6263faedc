"""Summit-height estimators (eq. 13 and the asymmetric one) against the closed form and against
the dynamics model's true apex."""

import numpy as np
import pytest
from one_hop import one_hop

from hop_height.summit import summit_asymmetric, summit_from_flight_time


@pytest.mark.parametrize("h,drop", [(0.3, 0.0), (0.5, 0.1), (0.8, -0.05), (1.2, 0.1)])
def test_estimators_invert_ballistic_flight(h, drop):
    g_up, g_down = 11.0, 8.6
    t_flight = np.sqrt(2 * h / g_up) + np.sqrt(2 * (h + drop) / g_down)
    assert summit_asymmetric(t_flight, drop, g_up, g_down) == pytest.approx(h, abs=1e-12)
    g = 9.81
    t_sym = np.sqrt(2 * h / g) + np.sqrt(2 * (h + drop) / g)
    assert summit_asymmetric(t_sym, drop, g, g) == pytest.approx(h, abs=1e-12)
    # eq. 13 is the first-order solution: exact for no drop, close otherwise
    assert summit_from_flight_time(t_sym, drop, g) == pytest.approx(h, abs=0.005 if drop else 1e-12)


def test_estimators_reject_bad_flight_times():
    for bad in (0.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="flight time"):
            summit_from_flight_time(bad, 0.0, 11.0)
    with pytest.raises(ValueError, match="accelerations"):
        summit_asymmetric(0.5, 0.0, 11.0, 0.0)
    assert np.isnan(summit_asymmetric(0.05, 0.5, 11.0, 8.6))  # too short for that drop


@pytest.mark.parametrize("k,h_b", [(1100.0, 0.30), (1500.0, 0.28), (2000.0, 0.32)])
def test_estimators_against_the_models_true_apex(robot_model, k, h_b):
    hop = one_hop(robot_model, k, h_b)
    (t_lo, z_lo, leg_lo, _), (t_td, z_td, leg_td, _), apex = hop.liftoff, hop.touchdown, hop.apex_m
    true_rise = apex - z_lo
    drop = leg_lo - leg_td  # from the encoders only: same ground at both ends
    assert drop == pytest.approx(z_lo - z_td, abs=1e-3)
    asym = summit_asymmetric(t_td - t_lo, drop, robot_model.g_up_m_s2, robot_model.g_down_m_s2)
    eq13 = summit_from_flight_time(t_td - t_lo, drop, robot_model.g_up_m_s2)
    assert abs(asym - true_rise) < 0.005, (asym, true_rise)
    # eq. 13 with one g' ignores that the trunk falls more slowly than it rises: it overestimates
    assert eq13 > true_rise + 0.005
