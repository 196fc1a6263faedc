"""The height map h = f(k, h_B) and its inverse k = S(h_d, h_B) (paper eq. 15-18). Pure numpy.

    h = p0 + p1 k + p2 h_B + p3 k^2 + p4 k h_B + p5 h_B^2                        (eq. 17)

fitted by linear least squares over simulated takeoffs (eq. 18). For a target h_d the stiffness is
the root of  p3 k^2 + (p1 + p4 h_B) k + (p0 + p2 h_B + p5 h_B^2 - h_d) = 0  on the branch where
dh/dk > 0 (more stiffness, higher hop), clamped to the stiffness limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, NamedTuple

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: The paper's coefficients p0..p5 (section 5.1), for comparison.
PAPER_COEFFICIENTS: tuple[float, ...] = (0.426, 0.00156, -5.341, 2.2e-8, -0.00356, 10.68)


class UnreachableHeightError(ValueError):
    """A target height that no stiffness within the limits reaches from this bottom height."""


def design_matrix(k: FloatArray, h_b: FloatArray) -> FloatArray:
    """Columns (1, k, h_B, k^2, k h_B, h_B^2), shape (n, 6)."""
    k = np.asarray(k, dtype=float).ravel()
    h_b = np.asarray(h_b, dtype=float).ravel()
    return np.stack((np.ones_like(k), k, h_b, k * k, k * h_b, h_b * h_b), axis=-1)


@dataclass(frozen=True)
class HeightMap:
    """Coefficients p0..p5 and the statistics and domain of the fit."""

    coefficients: tuple[float, ...]
    r_squared: float = float("nan")
    rms_residual_m: float = float("nan")
    max_residual_m: float = float("nan")
    k_range_n_per_m: tuple[float, float] = (800.0, 3000.0)
    h_b_range_m: tuple[float, float] = (0.2, 0.45)
    samples: int = 0
    provenance: Mapping[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if len(self.coefficients) != 6 or not all(np.isfinite(c) for c in self.coefficients):
            raise ValueError(f"HeightMap.coefficients must be 6 finite numbers, got {self.coefficients}")
        for name in ("k_range_n_per_m", "h_b_range_m"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise ValueError(f"HeightMap.{name} must be an increasing pair, got {(lo, hi)}")

    def predict(self, k: FloatArray, h_b: FloatArray) -> FloatArray:
        """h = f(k, h_B) [m] (eq. 17)."""
        shape = np.broadcast(np.asarray(k), np.asarray(h_b)).shape
        k_b, h_b_b = np.broadcast_arrays(np.asarray(k, float), np.asarray(h_b, float))
        return (design_matrix(k_b, h_b_b) @ np.asarray(self.coefficients)).reshape(shape)

    def to_dict(self) -> dict[str, Any]:
        return {
            "coefficients": [float(c) for c in self.coefficients],
            "r_squared": float(self.r_squared), "rms_residual_m": float(self.rms_residual_m),
            "max_residual_m": float(self.max_residual_m),
            "k_range_n_per_m": [float(v) for v in self.k_range_n_per_m],
            "h_b_range_m": [float(v) for v in self.h_b_range_m], "samples": int(self.samples),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "HeightMap":
        try:
            return cls(
                coefficients=tuple(float(c) for c in data["coefficients"]),
                r_squared=float(data.get("r_squared", float("nan"))),
                rms_residual_m=float(data.get("rms_residual_m", float("nan"))),
                max_residual_m=float(data.get("max_residual_m", float("nan"))),
                k_range_n_per_m=tuple(float(v) for v in data["k_range_n_per_m"]),  # type: ignore[arg-type]
                h_b_range_m=tuple(float(v) for v in data["h_b_range_m"]),  # type: ignore[arg-type]
                samples=int(data.get("samples", 0)),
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
