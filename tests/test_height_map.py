"""Height map (eq. 15-18): the fit recovers known coefficients, the solver inverts the map."""

import numpy as np
import pytest

from hop_height.height_map import (
    PAPER_COEFFICIENTS, HeightMap, design_matrix, fit_height_map, solve_stiffness)

PAPER = HeightMap(PAPER_COEFFICIENTS, k_range_n_per_m=(1000.0, 2500.0), h_b_range_m=(0.25, 0.4))


def test_fit_recovers_known_coefficients_from_synthetic_data():
    rng = np.random.default_rng(3)
    k = rng.uniform(800, 2600, 5000)
    h_b = rng.uniform(0.24, 0.42, 5000)
    h = design_matrix(k, h_b) @ np.array(PAPER_COEFFICIENTS)
    fit = fit_height_map(k, h_b, h + rng.normal(0, 1e-4, h.size))
    np.testing.assert_allclose(fit.coefficients, PAPER_COEFFICIENTS, rtol=0.05, atol=1e-8)
    assert fit.r_squared > 0.9999
    assert fit.rms_residual_m == pytest.approx(1e-4, rel=0.1)
    assert fit.k_range_n_per_m[0] >= 800 and fit.h_b_range_m[1] <= 0.42


def test_fit_ignores_failed_simulations_and_needs_enough_data():
    k = np.linspace(1000, 2000, 20)
    h_b = np.linspace(0.25, 0.35, 20)
    h = PAPER.predict(k, h_b)
    h[3] = np.nan
    assert fit_height_map(k, h_b, h).samples == 19
    with pytest.raises(ValueError, match="at least 6"):
        fit_height_map(k[:5], h_b[:5], h[:5])


@pytest.mark.parametrize("h_b", [0.26, 0.3, 0.35])
@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9])
def test_solver_inverts_the_map(h_b, fraction):
    lo, hi = PAPER.predict(1000.0, h_b), PAPER.predict(2500.0, h_b)
    target = lo + fraction * (hi - lo)
    sol = solve_stiffness(PAPER, target, h_b, 1000.0, 2500.0)
    assert sol.reachable and not sol.clamped
    assert PAPER.predict(sol.k_n_per_m, h_b) == pytest.approx(target, abs=1e-9)


def test_solver_picks_the_increasing_branch():
    # a concave map: two roots for most heights, the one with dh/dk > 0 is wanted
    concave = HeightMap((0.0, 0.002, 0.0, -5e-7, 0.0, 0.0))  # peak at k = 2000
    sol = solve_stiffness(concave, 1.5, 0.3, 500.0, 1900.0)
    assert sol.k_n_per_m == pytest.approx(1000.0)


def test_unreachable_targets_are_clamped_and_reported():
    high = solve_stiffness(PAPER, 5.0, 0.3, 1000.0, 2500.0)
    assert not high.reachable and high.clamped and high.k_n_per_m == 2500.0
    low = solve_stiffness(PAPER, 0.01, 0.3, 1000.0, 2500.0)
    assert not low.reachable and low.clamped and low.k_n_per_m == 1000.0


@pytest.mark.parametrize("args", [(float("nan"), 0.3), (0.5, float("nan")), (0.5, float("inf"))])
def test_solver_rejects_non_finite_input(args):
    with pytest.raises(ValueError, match="finite"):
        solve_stiffness(PAPER, *args, 1000.0, 2500.0)


def test_height_map_round_trips_through_a_dict():
    fit = fit_height_map(*np.meshgrid(np.linspace(1000, 2000, 10), np.linspace(0.25, 0.35, 10)),
                         PAPER.predict(*np.meshgrid(np.linspace(1000, 2000, 10), np.linspace(0.25, 0.35, 10))))
    again = HeightMap.from_dict(fit.to_dict())
    assert again.coefficients == fit.coefficients and again.h_b_range_m == fit.h_b_range_m
    with pytest.raises(ValueError, match="6 finite"):
        HeightMap((1.0, 2.0))
    with pytest.raises(ValueError, match="missing"):
        HeightMap.from_dict({"coefficients": list(PAPER_COEFFICIENTS)})
