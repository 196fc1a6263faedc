"""Forward speed (hop_height.forward, issue 25): the foot placement law against the analytic neutral
point of a spring-loaded inverted pendulum (SLIP: a point mass on a massless spring leg, the model
Raibert's law is made for), the speed estimate from synthetic stances, the stance time learnt, a
SLIP that hops to a schedule of speeds under the law, and bad parameters refused.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hop_height.forward import (
    ForwardParams,
    ForwardState,
    Stance,
    hop_speed_m_s,
    learn,
    neutral_point_m,
    stance_speed_m_s,
    touchdown_angle_rad,
)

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


PARAMS = ForwardParams(speed_gain_s=0.06, max_angle_rad=0.6, learn_weight=0.5, min_speed_m_s=0.05)


def _observed(out: dict, speed_before: float) -> Stance:
    return Stance(out["toe_td"], out["toe_lo"], out["stance_s"], speed_before, out["vx"])


@pytest.mark.parametrize("speed_m_s", [0.5, 1.0, 1.5])
def test_the_neutral_point_is_the_slips_symmetric_stance(speed_m_s):
    """Taught the symmetric stance itself, the law with no correction (the target is the speed)
    puts the foot where that stance had it. The ratio matters: the hip slows in mid-stance, and
    the neutral point of the flight speed alone (rho 1) is further off than the law by 10x."""
    theta, out = _symmetric_angle(0.62, speed_m_s)
    assert out["vz"] == pytest.approx(-_landing(0.62, speed_m_s, theta)[1], rel=1e-3)   # symmetric indeed
    assert out["vx"] == pytest.approx(speed_m_s, rel=1e-4)
    state = learn(PARAMS, ForwardState(), _observed(out, speed_m_s))
    law = touchdown_angle_rad(PARAMS, state, speed_m_s, REST_M)
    by_flight_speed = math.asin(neutral_point_m(speed_m_s, out["stance_s"]) / REST_M)
    print(f"v {speed_m_s}: symmetric {theta:.5f} rad, law {law:.5f}, rho 1 {by_flight_speed:.5f}, "
          f"stance mean {state.stance_speed_m_s:.4f} m/s, rho {state.ratio:.4f}, T_s {out['stance_s']:.4f} s")
    assert law == pytest.approx(theta, abs=2e-4)
    assert state.ratio < 1.0 and abs(by_flight_speed - theta) > 10 * abs(law - theta)


def test_the_speed_estimate_is_the_stances_mean():
    """A synthetic stance: the hip at a speed that dips and recovers, the toe's x read through
    encoder-sized steps; the estimate is the travel over the time, whatever the profile."""
    t = np.linspace(0.0, 0.18, 91)
    v = 0.8 - 0.15 * np.sin(np.pi * t / t[-1])
    hip_x = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
    toe_x = 0.07 - hip_x
    step = 2 * math.pi / (4 * 4096 * 31) * 0.35      # a count at the toe, about
    toe_read = np.round(toe_x / step) * step
    measured = stance_speed_m_s(toe_read[0], toe_read[-1], t[-1] - t[0])
    assert measured == pytest.approx(hip_x[-1] / t[-1], abs=1e-4)
    state = learn(PARAMS, ForwardState(), Stance(toe_read[0], toe_read[-1], t[-1], v[0], v[-1]))
    assert state.ratio == pytest.approx(measured / 0.8, abs=1e-3) and state.speed_m_s == v[-1]
    assert math.isnan(stance_speed_m_s(0.1, 0.0, 0.0)) and math.isnan(stance_speed_m_s(math.nan, 0.0, 0.1))
    assert hop_speed_m_s(0.7, 0.2, 0.8, 0.6) == pytest.approx((0.14 + 0.48) / 0.8)


def test_the_stance_is_learnt_and_bad_stances_leave_it():
    state = learn(PARAMS, ForwardState(), Stance(0.05, -0.05, 0.2, 0.55, 0.55))
    assert state.stance_s == 0.2 and state.ratio == pytest.approx(0.5 / 0.55)
    for _ in range(30):
        state = learn(PARAMS, state, Stance(0.05, -0.05, 0.16, 0.7, 0.7))
    assert state.stance_s == pytest.approx(0.16, abs=1e-6) and state.ratio == pytest.approx(0.625 / 0.7, abs=1e-6)
    assert learn(PARAMS, state, Stance(0.05, -0.05, math.nan, 0.7, 0.7)) == state
    assert learn(PARAMS, state, Stance(0.05, -0.05, -0.1, 0.7, 0.7)) == state
    standing = learn(PARAMS, state, Stance(0.0, 0.0, 0.16, 0.0, 0.0))   # hopping in place: no ratio to learn
    assert standing.ratio == state.ratio and standing.speed_m_s == 0.0
    assert math.isnan(learn(PARAMS, ForwardState(), Stance(0.0, 0.0, 0.16, 0.0, 0.0)).ratio)


def test_a_slip_hops_to_the_commanded_speeds():
    """The law in a loop on the SLIP, taught by each stance: speeds 0 -> 0.5 -> 1.0 -> 0.3 -> -0.5
    -> 0 m/s, 12 hops each: the mean speed over a hop within 0.05 m/s of the target from the 6th hop
    after each change (the issue's goal), the SLIP's energy kept (it has no losses)."""
    apex_z, vx, state = 0.65, 0.0, ForwardState()
    energy = G * apex_z
    for target in (0.0, 0.5, 1.0, 0.3, -0.5, 0.0):
        speeds = []
        for _ in range(12):
            theta = touchdown_angle_rad(PARAMS, state, target, REST_M)
            z, vz = _landing(apex_z, vx, theta)
            out = _stance(z, vx, vz, theta)
            state = learn(PARAMS, state, _observed(out, vx))
            vx = out["vx"]
            apex_z = out["z"] + out["vz"] ** 2 / (2.0 * G)
            assert out["vz"] > 0.0 and apex_z > REST_M, "the SLIP fell"
            flight_s = 2.0 * out["vz"] / G    # to the next touchdown at the same leg angle, about
            speeds.append(hop_speed_m_s(state.stance_speed_m_s, out["stance_s"], vx, flight_s))
        print(f"target {target:+.1f}: " + " ".join(f"{s:+.3f}" for s in speeds))
        assert all(abs(s - target) < 0.05 for s in speeds[5:]), (target, speeds)
        # no losses: what the speed takes, the height gives
        assert G * apex_z + 0.5 * vx ** 2 == pytest.approx(energy, rel=2e-3)


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="speed_gain_s"):
        ForwardParams(speed_gain_s=-0.1, max_angle_rad=0.5, learn_weight=0.5, min_speed_m_s=0.05)
    with pytest.raises(ValueError, match="max_angle_rad"):
        ForwardParams(speed_gain_s=0.05, max_angle_rad=2.0, learn_weight=0.5, min_speed_m_s=0.05)
    with pytest.raises(ValueError, match="learn_weight"):
        ForwardParams(speed_gain_s=0.05, max_angle_rad=0.5, learn_weight=0.0, min_speed_m_s=0.05)
    with pytest.raises(ValueError, match="min_speed_m_s"):
        ForwardParams(speed_gain_s=0.05, max_angle_rad=0.5, learn_weight=0.5, min_speed_m_s=0.0)
    params = ForwardParams(speed_gain_s=0.05, max_angle_rad=0.3, learn_weight=0.5, min_speed_m_s=0.05)
    assert touchdown_angle_rad(params, ForwardState(), 0.5, 0.5) == 0.0       # no stance seen yet: straight down
    fast = ForwardState(speed_m_s=5.0, stance_s=0.2)
    assert touchdown_angle_rad(params, fast, 0.0, 0.5) == 0.3                 # clipped
    assert touchdown_angle_rad(params, fast._replace(speed_m_s=-5.0), 0.0, 0.5) == -0.3
