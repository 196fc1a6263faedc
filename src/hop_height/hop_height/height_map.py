"""The height map h = f(k, h_B) and its inverse k = S(h_d, h_B) (paper eq. 15-18). Pure numpy.

Two forms of the same simulated takeoffs:

- ``quadratic`` (the paper's eq. 17), fitted by linear least squares (eq. 18):

      h = p0 + p1 k + p2 h_B + p3 k^2 + p4 k h_B + p5 h_B^2

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, NamedTuple

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: The forms a HeightMap can predict with.
FORMS = ("quadratic", "grid")

#: The paper's coefficients p0..p5 (section 5.1), for comparison.
PAPER_COEFFICIENTS: tuple[float, ...] = (0.426, 0.00156, -5.341, 2.2e-8, -0.00356, 10.68)


def design_matrix(k: FloatArray, h_b: FloatArray) -> FloatArray:
    """Columns (1, k, h_B, k^2, k h_B, h_B^2), shape (n, 6)."""
    k = np.asarray(k, dtype=float).ravel()
    h_b = np.asarray(h_b, dtype=float).ravel()
    return np.stack((np.ones_like(k), k, h_b, k * k, k * h_b, h_b * h_b), axis=-1)


def _cell(nodes: FloatArray, x: FloatArray) -> tuple[NDArray[np.intp], FloatArray]:
    """Index of the grid cell for x (edge cells outside the grid) and the weight of its upper node
    (outside [0, 1] there: linear extrapolation)."""
    i = np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, nodes.size - 2)
    return i, (x - nodes[i]) / (nodes[i + 1] - nodes[i])


@dataclass(frozen=True)
class HeightMap:
    """Coefficients p0..p5 and the statistics and domain of the fit; optionally the grid of
    simulated heights (``heights_m[i][j]`` at ``h_b_grid_m[i]``, ``k_grid_n_per_m[j]``) and which
    form predicts."""

    coefficients: tuple[float, ...]
    r_squared: float = float("nan")
    rms_residual_m: float = float("nan")
    max_residual_m: float = float("nan")
    k_range_n_per_m: tuple[float, float] = (800.0, 3000.0)
    h_b_range_m: tuple[float, float] = (0.2, 0.45)
    samples: int = 0
    provenance: Mapping[str, Any] = field(default_factory=dict, compare=False)
    form: str = "quadratic"
    k_grid_n_per_m: tuple[float, ...] = ()
    h_b_grid_m: tuple[float, ...] = ()
    heights_m: tuple[tuple[float, ...], ...] = ()
    #: Interpolation error of the grid form, checked on nodes left out of a grid of half the density.
    grid_check_rms_m: float = float("nan")
    grid_check_max_m: float = float("nan")

    def __post_init__(self) -> None:
        if len(self.coefficients) != 6 or not all(np.isfinite(c) for c in self.coefficients):
            raise ValueError(f"HeightMap.coefficients must be 6 finite numbers, got {self.coefficients}")
        for name in ("k_range_n_per_m", "h_b_range_m"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise ValueError(f"HeightMap.{name} must be an increasing pair, got {(lo, hi)}")
        if self.form not in FORMS:
            raise ValueError(f"HeightMap.form must be one of {FORMS}, got {self.form!r}")
        if self.form == "grid" and not self.heights_m:
            raise ValueError("HeightMap.form 'grid' needs the grid of heights (recalibrate: make calibrate)")
        if self.heights_m:
            k_nodes, h_nodes = np.asarray(self.k_grid_n_per_m, float), np.asarray(self.h_b_grid_m, float)
            heights = np.asarray(self.heights_m, dtype=float)
            for name, nodes in (("k_grid_n_per_m", k_nodes), ("h_b_grid_m", h_nodes)):
                if (nodes.ndim != 1 or nodes.size < 2 or not np.all(np.isfinite(nodes))
                        or not np.all(np.diff(nodes) > 0)):
                    raise ValueError(f"HeightMap.{name} must be at least 2 increasing finite numbers")
            if heights.shape != (h_nodes.size, k_nodes.size) or not np.all(np.isfinite(heights)):
                raise ValueError(f"HeightMap.heights_m must be {h_nodes.size} rows of {k_nodes.size} finite "
                                 f"heights (one row per h_B node), got shape {heights.shape}")
            object.__setattr__(self, "_grid", (k_nodes, h_nodes, heights))

    def with_form(self, form: str) -> "HeightMap":
        """The same map predicting with another form (ValueError if it lacks what that form needs)."""
        return replace(self, form=form)

    def predict(self, k: FloatArray, h_b: FloatArray) -> FloatArray:
        """h = f(k, h_B) [m]: eq. 17, or the grid of simulated heights."""
        shape = np.broadcast(np.asarray(k), np.asarray(h_b)).shape
        k_b, h_b_b = np.broadcast_arrays(np.asarray(k, float), np.asarray(h_b, float))
        if self.form == "grid":
            return self._predict_grid(k_b.ravel(), h_b_b.ravel()).reshape(shape)
        return (design_matrix(k_b, h_b_b) @ np.asarray(self.coefficients)).reshape(shape)

    def _predict_grid(self, k: FloatArray, h_b: FloatArray) -> FloatArray:
        k_nodes, h_nodes, heights = self._grid  # type: ignore[attr-defined]
        j, u = _cell(k_nodes, k)
        i, v = _cell(h_nodes, h_b)
        return ((1 - v) * ((1 - u) * heights[i, j] + u * heights[i, j + 1])
                + v * ((1 - u) * heights[i + 1, j] + u * heights[i + 1, j + 1]))

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "form": self.form,
            "coefficients": [float(c) for c in self.coefficients],
            "r_squared": float(self.r_squared), "rms_residual_m": float(self.rms_residual_m),
            "max_residual_m": float(self.max_residual_m),
            "k_range_n_per_m": [float(v) for v in self.k_range_n_per_m],
            "h_b_range_m": [float(v) for v in self.h_b_range_m], "samples": int(self.samples),
        }
        if self.heights_m:
            out.update({
                "grid_check_rms_m": float(self.grid_check_rms_m), "grid_check_max_m": float(self.grid_check_max_m),
                "k_grid_n_per_m": [float(v) for v in self.k_grid_n_per_m],
                "h_b_grid_m": [float(v) for v in self.h_b_grid_m],
                # One flat list, row by row (h_B nodes): ROS parameters hold no nested arrays.
                "heights_m": [round(float(h), 6) for row in self.heights_m for h in row],
            })
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "HeightMap":
        try:
            grid: dict[str, Any] = {}
            if "heights_m" in data:
                k_nodes = tuple(float(v) for v in data["k_grid_n_per_m"])
                h_nodes = tuple(float(v) for v in data["h_b_grid_m"])
                flat = [float(v) for v in data["heights_m"]]
                if len(flat) != len(k_nodes) * len(h_nodes):
                    raise ValueError(f"height map heights_m has {len(flat)} values for a grid of "
                                     f"{len(h_nodes)} x {len(k_nodes)}")
                grid = {"k_grid_n_per_m": k_nodes, "h_b_grid_m": h_nodes,
                        "heights_m": tuple(tuple(flat[r * len(k_nodes):(r + 1) * len(k_nodes)])
                                           for r in range(len(h_nodes))),
                        "grid_check_rms_m": float(data.get("grid_check_rms_m", float("nan"))),
                        "grid_check_max_m": float(data.get("grid_check_max_m", float("nan")))}
            return cls(
                coefficients=tuple(float(c) for c in data["coefficients"]),
                r_squared=float(data.get("r_squared", float("nan"))),
                rms_residual_m=float(data.get("rms_residual_m", float("nan"))),
                max_residual_m=float(data.get("max_residual_m", float("nan"))),
                k_range_n_per_m=tuple(float(v) for v in data["k_range_n_per_m"]),  # type: ignore[arg-type]
                h_b_range_m=tuple(float(v) for v in data["h_b_range_m"]),  # type: ignore[arg-type]
                samples=int(data.get("samples", 0)),
                form=str(data.get("form", "quadratic")),
                **grid,
            )
        except (KeyError, TypeError) as err:
            raise ValueError(f"height map is missing or has a malformed field: {err}") from err


def fit_height_map(k: FloatArray, h_b: FloatArray, h: FloatArray,
                   provenance: Mapping[str, Any] | None = None) -> HeightMap:
    """Least-squares fit of eq. 17 (eq. 18) over finite samples, with R^2 and residuals."""
    k = np.asarray(k, dtype=float).ravel()
    h_b = np.asarray(h_b, dtype=float).ravel()
    h = np.asarray(h, dtype=float).ravel()
    if not (k.shape == h_b.shape == h.shape):
        raise ValueError(f"k, h_B and h must have the same length, got {k.shape}, {h_b.shape}, {h.shape}")
    ok = np.isfinite(k) & np.isfinite(h_b) & np.isfinite(h)
    if ok.sum() < 6:
        raise ValueError(f"need at least 6 finite samples to fit 6 coefficients, got {int(ok.sum())}")
    k, h_b, h = k[ok], h_b[ok], h[ok]
    a = design_matrix(k, h_b)
    coef, *_ = np.linalg.lstsq(a, h, rcond=None)
    residual = h - a @ coef
    total = float(np.sum((h - h.mean()) ** 2))
    r2 = 1.0 - float(np.sum(residual ** 2)) / total if total > 0 else float("nan")
    return HeightMap(
        coefficients=tuple(float(c) for c in coef), r_squared=r2,
        rms_residual_m=float(np.sqrt(np.mean(residual ** 2))),
        max_residual_m=float(np.max(np.abs(residual))),
        k_range_n_per_m=(float(k.min()), float(k.max())), h_b_range_m=(float(h_b.min()), float(h_b.max())),
        samples=int(k.size), provenance=dict(provenance or {}))


def grid_height_map(k_values: FloatArray, h_b_values: FloatArray, heights: FloatArray,
                    provenance: Mapping[str, Any] | None = None) -> HeightMap:
    """Both forms from a full grid of simulated heights (``heights[i, j]`` at ``h_b_values[i]``,
    ``k_values[j]``): eq. 17 fitted over it, and the grid itself, predicting (form ``grid``).

    The grid's interpolation error is checked honestly: the map of every other node predicts the
    nodes it left out (an upper bound, that grid being twice as coarse). Heights that did not come
    out of the simulation (NaN: no liftoff) are a ValueError: narrow the grid.
    """
    k_values = np.asarray(k_values, dtype=float).ravel()
    h_b_values = np.asarray(h_b_values, dtype=float).ravel()
    heights = np.asarray(heights, dtype=float)
    if heights.shape != (h_b_values.size, k_values.size):
        raise ValueError(f"heights must have shape {(h_b_values.size, k_values.size)}, got {heights.shape}")
    if not np.all(np.isfinite(heights)):
        raise ValueError(f"{int((~np.isfinite(heights)).sum())} grid takeoffs gave no height: narrow the grid")
    k_grid, h_grid = np.meshgrid(k_values, h_b_values)
    quadratic = fit_height_map(k_grid, h_grid, heights, provenance)
    check_rms = check_max = float("nan")
    if k_values.size >= 5 and h_b_values.size >= 5:
        kc, hc = k_values[::2], h_b_values[::2]
        coarse = replace(quadratic, form="grid", k_grid_n_per_m=tuple(kc), h_b_grid_m=tuple(hc),
                         heights_m=tuple(map(tuple, heights[::2, ::2])))
        left_out = np.ones_like(heights, dtype=bool)
        left_out[::2, ::2] = False
        inside = left_out & (k_grid <= kc[-1]) & (h_grid <= hc[-1])
        error = coarse.predict(k_grid[inside], h_grid[inside]) - heights[inside]
        check_rms, check_max = float(np.sqrt(np.mean(error ** 2))), float(np.max(np.abs(error)))
    return replace(quadratic, form="grid", k_grid_n_per_m=tuple(float(v) for v in k_values),
                   h_b_grid_m=tuple(float(v) for v in h_b_values),
                   heights_m=tuple(tuple(float(h) for h in row) for row in heights),
                   grid_check_rms_m=check_rms, grid_check_max_m=check_max)


class StiffnessSolution(NamedTuple):
    """The takeoff stiffness for a target, and whether the target could be met."""

    k_n_per_m: float
    predicted_height_m: float
    reachable: bool
    clamped: bool


def solve_stiffness(height_map: HeightMap, target_height_m: float, h_b_m: float,
                    k_min_n_per_m: float, k_max_n_per_m: float) -> StiffnessSolution:
    """k = S(h_d, h_B) (eq. 16): the root on the increasing branch, clamped to [k_min, k_max].

    reachable=False (and clamped=True) when the target lies outside [f(k_min), f(k_max)] for this
    h_B; the caller decides whether to reject the target or take the clamped stiffness.
    """
    for name, value in (("target_height_m", target_height_m), ("h_b_m", h_b_m),
                        ("k_min_n_per_m", k_min_n_per_m), ("k_max_n_per_m", k_max_n_per_m)):
        if not np.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value}")
    if not 0.0 < k_min_n_per_m < k_max_n_per_m:
        raise ValueError(f"need 0 < k_min < k_max, got {k_min_n_per_m}, {k_max_n_per_m}")
    p0, p1, p2, p3, p4, p5 = height_map.coefficients
    h_lo = float(height_map.predict(k_min_n_per_m, h_b_m))
    h_hi = float(height_map.predict(k_max_n_per_m, h_b_m))
    if h_hi <= h_lo:
        raise ValueError(f"height map does not increase with k at h_B = {h_b_m} m "
                         f"(f(k_min) = {h_lo:.3f}, f(k_max) = {h_hi:.3f})")
    if target_height_m <= h_lo:
        return StiffnessSolution(k_min_n_per_m, h_lo, bool(np.isclose(target_height_m, h_lo)), True)
    if target_height_m >= h_hi:
        return StiffnessSolution(k_max_n_per_m, h_hi, bool(np.isclose(target_height_m, h_hi)), True)
    if height_map.form == "grid":
        k = _grid_root(height_map, target_height_m, h_b_m, k_min_n_per_m, k_max_n_per_m)
        return StiffnessSolution(k, float(height_map.predict(k, h_b_m)), True, False)
    a = p3
    b = p1 + p4 * h_b_m
    c = p0 + p2 * h_b_m + p5 * h_b_m ** 2 - target_height_m
    if abs(a) < 1e-15:
        k = -c / b
    else:
        disc = max(b * b - 4.0 * a * c, 0.0)
        roots = ((-b + np.sqrt(disc)) / (2 * a), (-b - np.sqrt(disc)) / (2 * a))
        # dh/dk = 2 a k + b > 0 on the branch we want; between f(k_min) and f(k_max) one root lies there.
        inside = [r for r in roots if k_min_n_per_m <= r <= k_max_n_per_m and 2 * a * r + b > 0]
        k = inside[0] if inside else min(roots, key=lambda r: abs(r - 0.5 * (k_min_n_per_m + k_max_n_per_m)))
    k = float(np.clip(k, k_min_n_per_m, k_max_n_per_m))
    return StiffnessSolution(k, float(height_map.predict(k, h_b_m)), True, False)


def _grid_root(height_map: HeightMap, target_m: float, h_b_m: float, k_min: float, k_max: float) -> float:
    """The smallest k in [k_min, k_max] where the piecewise-linear profile at h_B rises through the
    target (the caller has checked f(k_min) < target < f(k_max), so one exists). Between the k
    nodes the map is linear in k, so the root is exact on its segment."""
    k_nodes = np.asarray(height_map.k_grid_n_per_m, dtype=float)
    inner = k_nodes[(k_nodes > k_min) & (k_nodes < k_max)]
    ks = np.concatenate(([k_min], inner, [k_max]))
    hs = height_map.predict(ks, np.full_like(ks, h_b_m))
    rising = np.flatnonzero((hs[:-1] < target_m) & (hs[1:] >= target_m))
    j = int(rising[0])
    return float(ks[j] + (target_m - hs[j]) * (ks[j + 1] - ks[j]) / (hs[j + 1] - hs[j]))


#: The node whose section of height_map.yaml holds the map.
HEIGHT_MAP_SECTION = "hop_planner"


def load_height_map(path: Path | str | None = None) -> HeightMap:
    """The HeightMap in a height_map.yaml (default: the one in config/)."""
    from hop_vmc.config import ConfigError, config_path, load_parameters

    path = path or config_path("height_map.yaml")
    flat = load_parameters(path, HEIGHT_MAP_SECTION)
    data = {k.removeprefix("height_map."): v for k, v in flat.items() if k.startswith("height_map.")}
    try:
        return HeightMap.from_dict(data)
    except ValueError as err:
        raise ConfigError(f"{path}: {err}") from err
