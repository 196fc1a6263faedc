"""Height map (eq. 15-18): the fit recovers known coefficients, the solver inverts the map."""

import numpy as np
import pytest

from hop_height.height_map import (
    PAPER_COEFFICIENTS,
    HeightMap,
    design_matrix,
    fit_height_map,
    grid_height_map,
    solve_stiffness,
)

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


K_NODES = np.linspace(800.0, 2500.0, 100)
H_NODES = np.linspace(0.25, 0.36, 23)


def _saturating(k, h_b):
    """Like the torque-limited leg: linear in k, then bending flat (a kink no quadratic follows)."""
    k, h_b = np.broadcast_arrays(np.asarray(k, float), np.asarray(h_b, float))
    knee = 1500.0 + 4000.0 * (h_b - 0.25)
    return 0.4 + 6e-4 * np.minimum(k, knee) + 1e-4 * np.maximum(k - knee, 0.0) - 2.0 * (h_b - 0.3)


def _grid_map(fn):
    kg, hg = np.meshgrid(K_NODES, H_NODES)
    return grid_height_map(K_NODES, H_NODES, fn(kg, hg))


def test_the_grid_form_reproduces_a_bilinear_map_everywhere_also_outside():
    """Bilinear interpolation (and the edge cells' linear extrapolation) is exact for
    h = a + b k + c h_B + d k h_B: every point, not only the nodes."""
    def fn(k, h_b):
        return 0.2 + 4e-4 * k - 1.5 * h_b + 1e-3 * k * h_b
    grid = _grid_map(fn)
    rng = np.random.default_rng(5)
    k, h_b = rng.uniform(600, 2800, 500), rng.uniform(0.22, 0.40, 500)
    np.testing.assert_allclose(grid.predict(k, h_b), fn(k, h_b), atol=1e-12)
    assert grid.grid_check_max_m < 1e-12
    assert grid.predict(1234.0, 0.31).shape == ()


def test_the_grid_form_follows_a_kink_the_quadratic_cannot():
    grid = _grid_map(_saturating)
    rng = np.random.default_rng(6)
    k, h_b = rng.uniform(800, 2500, 2000), rng.uniform(0.25, 0.36, 2000)
    grid_error = np.abs(grid.predict(k, h_b) - _saturating(k, h_b)).max()
    quad_error = np.abs(grid.with_form("quadratic").predict(k, h_b) - _saturating(k, h_b)).max()
    assert grid_error < 0.003 < 0.02 < quad_error
    # the check on left-out nodes bounds the error between the nodes (its grid is twice as coarse)
    assert grid_error <= grid.grid_check_max_m + 1e-9
    assert grid.samples == K_NODES.size * H_NODES.size and grid.r_squared < 0.999


@pytest.mark.parametrize("h_b", [0.251, 0.3, 0.3333, 0.359])
@pytest.mark.parametrize("fraction", [0.02, 0.3, 0.6, 0.98])
def test_the_grid_solver_inverts_the_grid_exactly(h_b, fraction):
    grid = _grid_map(_saturating)
    lo, hi = grid.predict(800.0, h_b), grid.predict(2500.0, h_b)
    target = float(lo + fraction * (hi - lo))
    sol = solve_stiffness(grid, target, h_b, 800.0, 2500.0)
    assert sol.reachable and not sol.clamped
    assert float(grid.predict(sol.k_n_per_m, h_b)) == pytest.approx(target, abs=1e-9)
    assert sol.predicted_height_m == pytest.approx(target, abs=1e-9)
    # and within the k limits between the nodes, also ones that are not nodes
    inner = solve_stiffness(grid, float(grid.predict(1011.0, h_b)), h_b, 1003.0, 2222.0)
    assert inner.k_n_per_m == pytest.approx(1011.0, abs=1e-6)


def test_the_grid_solver_takes_the_first_rising_crossing_and_clamps():
    def bump(k, h_b):  # rises to k = 1600, dips, rises again: the lowest stiffness that reaches it
        return 0.3 + 5e-4 * (k - 800) - 8e-4 * np.clip(k - 1600, 0, 200) + 0 * h_b
    grid = _grid_map(bump)
    target = float(bump(1500.0, 0.3))
    assert solve_stiffness(grid, target, 0.3, 800.0, 2500.0).k_n_per_m == pytest.approx(1500.0, abs=1e-6)
    high = solve_stiffness(grid, 5.0, 0.3, 800.0, 2500.0)
    assert not high.reachable and high.clamped and high.k_n_per_m == 2500.0
    low = solve_stiffness(grid, 0.0, 0.3, 800.0, 2500.0)
    assert not low.reachable and low.clamped and low.k_n_per_m == 800.0


def test_the_grid_round_trips_through_a_dict_and_bad_grids_are_rejected():
    grid = _grid_map(_saturating)
    data = grid.to_dict()
    assert data["form"] == "grid" and len(data["heights_m"]) == K_NODES.size * H_NODES.size
    again = HeightMap.from_dict(data)
    k, h_b = np.array([900.0, 1700.0, 2400.0]), np.array([0.26, 0.31, 0.355])
    np.testing.assert_allclose(again.predict(k, h_b), grid.predict(k, h_b), atol=2e-6)   # stored to 1 um
    assert again.coefficients == grid.coefficients and again.grid_check_max_m == grid.grid_check_max_m
    quad = again.with_form("quadratic")
    assert quad.form == "quadratic" and float(quad.predict(1000.0, 0.3)) == pytest.approx(
        float((design_matrix(1000.0, 0.3) @ np.array(grid.coefficients))[0]))
    with pytest.raises(ValueError, match="values for a grid"):
        HeightMap.from_dict({**data, "heights_m": data["heights_m"][:-1]})
    with pytest.raises(ValueError, match="finite"):
        HeightMap.from_dict({**data, "heights_m": [float("nan")] * len(data["heights_m"])})
    with pytest.raises(ValueError, match="increasing"):
        HeightMap.from_dict({**data, "k_grid_n_per_m": data["k_grid_n_per_m"][::-1]})
    with pytest.raises(ValueError, match="form"):
        grid.with_form("cubic")
    with pytest.raises(ValueError, match="needs the grid"):
        PAPER.with_form("grid")
    with pytest.raises(ValueError, match="no height"):
        grid_height_map(K_NODES[:3], H_NODES[:2], np.array([[0.3, np.nan, 0.4], [0.3, 0.35, 0.4]]))
