"""Forward speed (hop_height.forward, issue 25): the foot placement law against the analytic neutral
point of a spring-loaded inverted pendulum (SLIP: a point mass on a massless spring leg, the model
Raibert's law is made for), the speed estimates from synthetic stances and hops, the stance's
rest angle and its learning, bad parameters. The law on the leg: tests/test_planar.py.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hop_height.forward import (
    ForwardParams,
    ForwardState,
    Stride,
    at_liftoff,
    at_touchdown,
    com_ahead_m,
    flight_speed_m_s,
    hop_speed_m_s,
    in_stance,
    learn_hop,
    learn_stance,
    neutral_point_m,
    stance_angle_rad,
    stance_speed_m_s,
    steered,
    touchdown_angle_rad,
)
from hop_height.sample import Sample
from hop_vmc.vmc import VmcTarget

G = 9.81
MASS_KG, REST_M, STIFF_N_M = 5.2, 0.5, 3000.0   # about the leg's mass, flight length, stance stiffness
DT_S = 1e-4


def _stance(z_m: float, vx: float, vz: float, theta: float) -> dict:
    """One SLIP stance from a touchdown at leg angle theta (toe ahead for theta > 0): the hip's
    state at the liftoff (the spring back at rest length), the stance time, the toe's x in the hip
    frame at both ends. RK4 on (x, z, vx, vz) with the foot at the origin."""
    def acc(s: np.ndarray) -> np.ndarray:
        x, z = s[0], s[1]
        length = math.hypot(x, z)
        f = STIFF_N_M * (REST_M - length) / MASS_KG
        return np.array([s[2], s[3], f * x / length, f * z / length - G])

    s = np.array([-REST_M * math.sin(theta), z_m, vx, vz])
    t = 0.0
    while True:
        k1 = acc(s)
        k2 = acc(s + 0.5 * DT_S * k1)
        k3 = acc(s + 0.5 * DT_S * k2)
        k4 = acc(s + DT_S * k3)
        new = s + DT_S / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += DT_S
        if math.hypot(new[0], new[1]) >= REST_M and t > 10 * DT_S:
            # back to rest length within this step: interpolate to the crossing
            l0, l1 = math.hypot(s[0], s[1]), math.hypot(new[0], new[1])
            frac = (REST_M - l0) / (l1 - l0)
            s, t = s + frac * (new - s), t - DT_S + frac * DT_S
            break
        s = new
    return {"x": s[0], "z": s[1], "vx": s[2], "vz": s[3], "stance_s": t,
            "toe_td": REST_M * math.sin(theta), "toe_lo": -s[0]}


def _landing(apex_z_m: float, vx: float, theta: float) -> tuple[float, float]:
    """(z, vz) at the touchdown of a flight from an apex at apex_z_m with the leg at theta."""
    z_td = REST_M * math.cos(theta)
    return z_td, -math.sqrt(2.0 * G * (apex_z_m - z_td))


def _symmetric_angle(apex_z_m: float, vx: float) -> tuple[float, dict]:
    """The touchdown angle whose stance gives the speed back unchanged (bisection: a foot further
    ahead brakes), and that stance."""
    lo, hi = 0.0, 0.6
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        z, vz = _landing(apex_z_m, vx, mid)
        out = _stance(z, vx, vz, mid)
        lo, hi = (mid, hi) if out["vx"] > vx else (lo, mid)
    theta = 0.5 * (lo + hi)
    z, vz = _landing(apex_z_m, vx, theta)
    return theta, _stance(z, vx, vz, theta)


def _params(**changes) -> ForwardParams:
    values = dict(speed_gain_s=0.06, max_angle_rad=0.6, learn_weight=0.5, stance_k_nm_per_rad=100.0,
                  stance_c_nms_per_rad=4.0, speed_per_rad_m_s=4.6, stance_gain_rad_s_per_m=0.05,
                  integral_gain_rad_s_per_m=0.15, max_stance_angle_rad=0.5)
    return ForwardParams(**{**values, **changes})


PARAMS = _params()


@pytest.mark.parametrize("speed_m_s", [0.5, 1.0, 1.5])
def test_the_neutral_point_is_the_slips_symmetric_stance(speed_m_s):
    """Taught the symmetric stance itself (its mean speed and time), the law with no correction
    (the target is the speed) puts the foot where that stance had it; the flight speed's neutral
    point is further off by over 10x (the hip slows in mid-stance)."""
    theta, out = _symmetric_angle(0.62, speed_m_s)
    assert out["vz"] == pytest.approx(-_landing(0.62, speed_m_s, theta)[1], rel=1e-3)   # symmetric indeed
    assert out["vx"] == pytest.approx(speed_m_s, rel=1e-4)
    state = learn_stance(PARAMS, ForwardState(), out["toe_td"], out["toe_lo"], out["stance_s"], out["vx"])
    law = touchdown_angle_rad(PARAMS, state._replace(speed_m_s=speed_m_s), speed_m_s, REST_M)
    by_flight_speed = math.asin(neutral_point_m(speed_m_s, out["stance_s"]) / REST_M)
    print(f"v {speed_m_s}: symmetric {theta:.5f} rad, law {law:.5f}, by the flight speed {by_flight_speed:.5f}, "
          f"stance mean {state.stance_speed_m_s:.4f} m/s, T_s {out['stance_s']:.4f} s")
    assert law == pytest.approx(theta, abs=2e-4)
    assert state.stance_speed_m_s < speed_m_s and abs(by_flight_speed - theta) > 10 * abs(law - theta)


def test_the_speed_estimates_are_the_stances_and_the_hops_means():
    """A synthetic stance: the hip at a speed that dips and recovers, the toe's x read through
    encoder-sized steps: its mean is the travel over the time, whatever the profile; the hop's adds
    the flight at the mean of the hip's rates at its two ends."""
    t = np.linspace(0.0, 0.18, 91)
    v = 0.8 - 0.15 * np.sin(np.pi * t / t[-1])
    hip_x = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
    toe_x = 0.07 - hip_x
    step = 2 * math.pi / (4 * 4096 * 31) * 0.35      # a count at the toe, about
    toe_read = np.round(toe_x / step) * step
    state = learn_stance(PARAMS, ForwardState(), toe_read[0], toe_read[-1], t[-1] - t[0], v[-1])
    assert state.stance_speed_m_s == pytest.approx(hip_x[-1] / t[-1], abs=1e-4)
    hop = learn_hop(PARAMS, state, 0.6, 0.7, 0.5)
    assert hop.speed_m_s == pytest.approx((hip_x[-1] + 0.5 * (0.8 + 0.7) * 0.6) / (t[-1] + 0.6), abs=1e-4)
    assert hop.offset_rad == pytest.approx(0.15 * (0.5 - hop.speed_m_s))
    assert math.isnan(stance_speed_m_s(0.1, 0.0, 0.0)) and math.isnan(stance_speed_m_s(math.nan, 0.0, 0.1))
    assert learn_stance(PARAMS, state, 0.1, 0.0, 0.0, 0.5) == state    # no stance time: nothing learnt
    assert learn_hop(PARAMS, ForwardState(), 0.6, 0.7, 0.5) == ForwardState()   # no stance before: no hop
    assert hop_speed_m_s(0.14, 0.2, 0.8, 0.6) == pytest.approx((0.14 + 0.48) / 0.8)


def test_the_stance_spring_drives_toward_the_target_and_learns_its_rest():
    """theta_s < 0 (toe behind: the spring pushes the hip forward) for a forward target, more so
    while the speed is short of it; a hop short of its target moves the rest the same way; within
    its limit; steered() gives the stance the spring, the flight the touchdown angle, the rail
    (None) the gains unchanged."""
    slow = ForwardState(speed_m_s=0.2, stance_speed_m_s=0.2, stance_s=0.25)
    at_speed = slow._replace(speed_m_s=0.5)
    assert stance_angle_rad(PARAMS, slow, 0.5) < stance_angle_rad(PARAMS, at_speed, 0.5) < 0.0
    assert stance_angle_rad(PARAMS, at_speed, 0.5) == pytest.approx(-0.5 / 4.6)
    assert stance_angle_rad(PARAMS, at_speed._replace(speed_m_s=-0.5), -0.5) == pytest.approx(0.5 / 4.6)
    assert stance_angle_rad(PARAMS, slow, 50.0) == -PARAMS.max_stance_angle_rad
    state = learn_stance(PARAMS, ForwardState(), 0.05, -0.05, 0.25, 0.3)
    short = learn_hop(PARAMS, state, 0.6, 0.3, 0.5)
    assert short.offset_rad > 0.0 and stance_angle_rad(PARAMS, short, 0.5) < stance_angle_rad(PARAMS, at_speed, 0.5)
    flight = VmcTarget(0.5, 0.0, 400.0, 10.0, 100.0, 4.0)
    stride = Stride(learnt=at_speed, target_m_s=0.5)
    in_stance = steered(PARAMS, stride, flight, True, 0.5)
    assert in_stance.leg_angle_rad == stance_angle_rad(PARAMS, at_speed, 0.5) and in_stance.k_angle_nm_per_rad == 100.0
    assert steered(PARAMS, stride, flight, False, 0.5).leg_angle_rad == touchdown_angle_rad(PARAMS, at_speed, 0.5, 0.5)
    assert steered(None, stride, flight, True, 0.5) == flight


def test_the_flights_speed_is_the_coms_less_the_booms_friction_and_the_legs_swing():
    """A flight the COM begins at v: with the boom's Coulomb friction a = f / m it slows at a (and
    stays put once stopped); the hip's mean speed is the COM's less the COM's move relative to the
    hip over the flight time. Against the closed forms, and a numeric integration of the COM."""
    params = ForwardParams(boom_friction_n=2.0, boom_mass_kg=0.5, mass_kg=5.5)
    a = 2.0 / 6.0
    flight_s = 0.6
    for v in (1.2, -0.7):
        t = np.linspace(0.0, flight_s, 60001)
        com_v = v - np.sign(v) * a * t
        assert flight_speed_m_s(params, v, 0.01, 0.04, flight_s) == pytest.approx(
            np.trapezoid(com_v, t) / flight_s - 0.03 / flight_s, abs=1e-6)
    slow = 0.1   # stops after 0.3 s: the mean over the flight is half of it over the stop time
    assert flight_speed_m_s(params, slow, 0.0, 0.0, flight_s) == pytest.approx(slow * (slow / a) / 2 / flight_s)
    assert flight_speed_m_s(replace(params, boom_friction_n=0.0), 0.8, 0.0, 0.0, flight_s) == 0.8
    assert math.isnan(flight_speed_m_s(params, 0.8, 0.0, 0.0, 0.0))


def _sample(t_s: float, toe_x_m: float, toe_x_rate_m_s: float, force_n: float, q2_rad: float = 0.3) -> Sample:
    return Sample(t_s=t_s, leg_length_m=0.5, hip_height_m=0.5, trunk_rate_m_s=0.0, leg_length_rate_m_s=0.0,
                  contact_force_n=force_n, q1_rad=-0.3, q2_rad=q2_rad, qd1_rad_s=0.5, qd2_rad_s=1.0,
                  toe_x_m=toe_x_m, toe_x_rate_m_s=toe_x_rate_m_s)


def test_the_flight_is_counted_from_the_last_loaded_stance_sample():
    """The unloading foot slides: its last samples' rates are not the hip's. The hop's flight counts
    from the last sample loaded above stick_force_n (its COM speed, its place), the stance's travel
    up to it, its time to the touchdown; a stance that never loaded it: from the liftoff's sample."""
    params = ForwardParams(stick_force_n=50.0, boom_friction_n=0.0, mass_kg=5.5, a1_kg_m=0.2, a2_kg_m=0.1)
    stride = at_touchdown(params, Stride(target_m_s=1.0), 1.0, _sample(1.0, 0.15, -1.0, 200.0, 0.2), 0.6)
    assert stride.touchdown == (1.0, 0.15, 0.2) and stride.stick is None
    loaded = _sample(1.2, -0.05, -1.0, 120.0)
    stride = in_stance(params, stride, loaded)
    stride = in_stance(params, stride, _sample(1.23, -0.08, -0.6, 10.0))   # sliding: not kept
    assert stride.stick is loaded
    lifted = at_liftoff(params, stride, 1.24, _sample(1.23, -0.08, -0.6, 10.0))
    com_x, com_rate = com_ahead_m(params, loaded)
    assert lifted.learnt.last_stance == pytest.approx((0.2, 0.2, 1.0 + com_rate, com_x, 0.04))
    x = _sample(2.0, 0.15, -0.9, 150.0)
    hop = at_touchdown(params, lifted, 2.0, x, 0.76).learnt
    flight = 1.0 + com_rate - (com_ahead_m(params, x)[0] - com_x) / 0.8
    assert hop.speed_m_s == pytest.approx((0.2 + flight * 0.8) / 1.0)
    # a ball foot rolls with the shank: its centre (the kinematics' toe) moves by -r dq2 over the ground
    ball = at_liftoff(replace(params, foot_radius_m=0.025), stride, 1.24, _sample(1.23, -0.08, -0.6, 10.0))
    assert ball.learnt.last_stance[:3] == pytest.approx((0.2 - 0.025 * (0.3 - 0.2), 0.2, 1.0 - 0.025 + com_rate))
    never = at_liftoff(params, stride._replace(stick=None), 1.24, _sample(1.23, -0.08, -0.6, 10.0))
    assert never.learnt.last_stance[2:4] == (0.6, pytest.approx(math.nan, nan_ok=True))


def test_bad_parameters_are_refused():
    for name, value in (("speed_gain_s", -0.1), ("max_angle_rad", 2.0), ("learn_weight", 0.0),
                        ("speed_per_rad_m_s", 0.0), ("integral_gain_rad_s_per_m", math.nan),
                        ("max_stance_angle_rad", 0.0)):
        with pytest.raises(ValueError, match=name):
            _params(**{name: value})
    params = _params(max_angle_rad=0.3)
    assert touchdown_angle_rad(params, ForwardState(), 0.5, 0.5) == 0.0       # no stance seen yet: straight down
    fast = ForwardState(speed_m_s=5.0, stance_speed_m_s=5.0, stance_s=0.2)
    assert touchdown_angle_rad(params, fast, 0.0, 0.5) == 0.3                 # clipped
    assert touchdown_angle_rad(params, fast._replace(speed_m_s=-5.0, stance_speed_m_s=-5.0), 0.0, 0.5) == -0.3
