"""hop-calibrate: simulate a grid of takeoffs, fit the height map, write config/height_map.yaml.

    hop-calibrate [--robot config/robot.yaml] [--calibration config/calibration.yaml]
                  [--output config/height_map.yaml] [--plot docs/height_map.png] [--k-count N ...]

The model is what the controller believes (robot.yaml); the grid and integration settings come
from calibration.yaml. The output file names where it came from (model parameters, grid, git-free
timestamp) and carries R^2, RMS and max residual and the domain it was fitted on.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from hop_height.height_map import HEIGHT_MAP_SECTION, PAPER_COEFFICIENTS, HeightMap, fit_height_map, grid_height_map
from hop_height.parameters import SPECS as HEIGHT_SPECS
from hop_height.planner_params import vmc_settings_from_parameters
from hop_sim.dynamics import GroundParams
from hop_sim.takeoff import TakeoffResult, TakeoffSetup, simulate_takeoff
from hop_vmc.config import ConfigError, RobotModel, config_path, load_parameters, parameter_files
from hop_vmc.parameters import value_of

NODE = "hop_calibrate"


def takeoff_setup_from_parameters(robot: Mapping[str, Any], calibration: Mapping[str, Any]) -> TakeoffSetup:
    """The controller around a takeoff as robot.yaml describes it (the planner reads the same keys),
    integrated as calibration.yaml's `integration.*` says (no flight_dt_s: dt_s all through)."""
    try:
        v = vmc_settings_from_parameters(robot)
    except KeyError as err:
        raise ConfigError(f"robot parameters lack {err}") from err
    return TakeoffSetup(
        takeoff_length_m=v.takeoff_length_m, takeoff_damping_ns_per_m=v.takeoff_c_ns_per_m,
        flight_length_m=v.flight_length_m, flight_k_n_per_m=v.flight_k_n_per_m,
        flight_c_ns_per_m=v.flight_c_ns_per_m, angle_k_nm_per_rad=v.angle_k_nm_per_rad,
        angle_c_nms_per_rad=v.angle_c_nms_per_rad, liftoff_length_m=v.liftoff_length_m,
        liftoff_force_n=(float(value_of(robot, "state_machine.liftoff_force_n", HEIGHT_SPECS))
                         if bool(value_of(robot, "contact.estimate", HEIGHT_SPECS)) else 0.0),
        dt_s=float(calibration["integration.dt_s"]), max_time_s=float(calibration["integration.max_time_s"]),
        flight_dt_s=float(calibration.get("integration.flight_dt_s", 0.0)))


def ground_from_parameters(flat: Mapping[str, Any], prefix: str = "ground.") -> GroundParams:
    fields_ = GroundParams.__dataclass_fields__
    return GroundParams(**{name: float(flat[prefix + name]) for name in fields_ if prefix + name in flat})


def run_grid(model: RobotModel, ground: GroundParams, setup: TakeoffSetup, k_values: np.ndarray,
             h_b_values: np.ndarray, chunk: int = 5000, progress: bool = True) -> tuple[np.ndarray, np.ndarray,
                                                                                        TakeoffResult]:
    """Simulate the full grid in vectorised chunks (they bound the memory and show progress; the
    larger, the less numpy's cost per call counts: chunks of 1000 took 1.7x as long as one of 5000)."""
    k_grid, h_grid = np.meshgrid(k_values, h_b_values)
    k_flat, h_flat = k_grid.ravel(), h_grid.ravel()
    parts = []
    for start in range(0, k_flat.size, chunk):
        parts.append(simulate_takeoff(model, ground, setup, k_flat[start:start + chunk], h_flat[start:start + chunk]))
        if progress:
            done = min(start + chunk, k_flat.size)
            print(f"\r  simulated {done}/{k_flat.size} takeoffs", end="", file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    merged = TakeoffResult(*(np.concatenate([getattr(p, f) for p in parts]) for f in TakeoffResult._fields))
    return k_flat, h_flat, merged


def write_height_map(path: Path, height_map: HeightMap, provenance: Mapping[str, Any]) -> None:
    document = {HEIGHT_MAP_SECTION: {"ros__parameters": {"height_map": height_map.to_dict()}},
                "provenance": dict(provenance)}
    header = ("# Written by hop-calibrate; do not edit by hand, run `make calibrate`.\n"
              "# form quadratic: h = p0 + p1 k + p2 h_B + p3 k^2 + p4 k h_B + p5 h_B^2  (paper eq. 17), k [N/m], h_B, "
              "h [m]\n"
              "# form grid: heights_m row by row (one row per h_b_grid_m node, one column per k_grid_n_per_m node),\n"
              "# bilinear between nodes; planner.height_map_form chooses (hop_height/height_map.py)\n")
    # Lists of numbers in flow style: the grid is 5000 heights.
    path.write_text(header + yaml.safe_dump(document, sort_keys=False, default_flow_style=None, width=110))


def plot(path: Path, k: np.ndarray, h_b: np.ndarray, h: np.ndarray, height_map: HeightMap) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    levels = np.unique(h_b)
    for value in levels[np.linspace(0, levels.size - 1, 5).astype(int)]:
        sel = np.isclose(h_b, value)
        order = np.argsort(k[sel])
        line, = ax1.plot(k[sel][order], h[sel][order], ".", ms=3)
        ax1.plot(k[sel][order], height_map.predict(k[sel][order], value), "-", color=line.get_color(),
                 label=f"h_B = {value:.3f} m")
    ax1.set_xlabel("takeoff stiffness k [N/m]")
    ax1.set_ylabel("summit height h [m]")
    ax1.set_title(f"simulated (dots) and fitted (lines), R² = {height_map.r_squared:.5f}")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    residual = (h - height_map.predict(k, h_b)) * 1000.0
    sc = ax2.scatter(k, h_b, c=residual, s=6, cmap="coolwarm", vmin=-np.abs(residual).max(),
                     vmax=np.abs(residual).max())
    fig.colorbar(sc, ax=ax2, label="residual [mm]")
    ax2.set_xlabel("takeoff stiffness k [N/m]")
    ax2.set_ylabel("bottom height h_B [m]")
    ax2.set_title(f"residuals: RMS {height_map.rms_residual_m * 1000:.1f} mm, max "
                  f"{height_map.max_residual_m * 1000:.1f} mm")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="hop-calibrate", description=__doc__.splitlines()[0])
    parser.add_argument("--robot", "--robot-params", dest="robot", default=None,
                        help="model parameters (default config/robot.yaml); base.yaml,overlay.yaml: later files win")
    parser.add_argument("--calibration", type=Path, default=None, help="grid (default config/calibration.yaml)")
    parser.add_argument("--output", type=Path, default=None, help="height map (default config/height_map.yaml)")
    parser.add_argument("--plot", type=Path, default=None, help="PNG of the fit (default: none)")
    parser.add_argument("--k-count", type=int, default=None, help="grid points in k (override)")
    parser.add_argument("--h-b-count", type=int, default=None, help="grid points in h_B (override)")
    parser.add_argument("--no-paper-domain", action="store_true", help="skip the paper-domain comparison")
    return parser.parse_args(argv)


def _provenance(robot_path: Any, cal_path: Any, n: int, failed: int, wall: float, k_values: np.ndarray,
                h_values: np.ndarray, model: RobotModel, setup: Any, ground: Any) -> dict[str, Any]:
    """What height_map.yaml was made from."""
    return {
        "tool": "hop-calibrate", "written_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "robot_file": str(robot_path), "calibration_file": str(cal_path), "simulations": n,
        "failed_takeoffs": failed, "wall_time_s": round(wall, 2),
        "grid": {"k_n_per_m": [float(k_values[0]), float(k_values[-1]), int(k_values.size)],
                 "h_b_m": [float(h_values[0]), float(h_values[-1]), int(h_values.size)]},
        "model": {"trunk_mass_kg": model.trunk_mass_kg, "foot_mass_kg": model.foot_mass_kg,
                  "gravity_m_s2": model.gravity_m_s2, "rail_friction_n": model.rail_friction_n,
                  "control_period_s": model.control_period_s,
                  "leg": asdict(model.geometry), "links": asdict(model.links), "actuator": asdict(model.actuator)},
        "takeoff": asdict(setup), "ground": asdict(ground),
    }


def _print_fit(height_map: HeightMap, result: Any, model: RobotModel) -> None:
    """The fit's quality and coefficients beside the paper's."""
    print(f"  quadratic (eq. 17): R^2 = {height_map.r_squared:.5f}, RMS residual "
          f"{height_map.rms_residual_m * 1000:.1f} mm, "
          f"max {height_map.max_residual_m * 1000:.1f} mm")
    print(f"  grid: interpolation error on left-out nodes of a half-density grid: RMS "
          f"{height_map.grid_check_rms_m * 1000:.2f} mm, max {height_map.grid_check_max_m * 1000:.2f} mm")
    names = ("p0", "p1", "p2", "p3", "p4", "p5")
    print("  coefficient      ours          paper")
    for name, ours, paper in zip(names, height_map.coefficients, PAPER_COEFFICIENTS):
        print(f"  {name:<10} {ours:>12.5g} {paper:>12.5g}")
    print(f"  summit heights: {np.nanmin(result.rise_m):.3f}-{np.nanmax(result.rise_m):.3f} m, "
          f"peak current {result.peak_current_a.max():.1f} A (limit {model.actuator.current_limit_a:.1f} A)")


def _paper_domain(model: RobotModel, ground: Any, setup: Any, cal: Mapping[str, Any]) -> dict[str, Any]:
    """Our takeoffs over the paper's domain against the paper's map, printed and for the provenance."""
    pk = np.linspace(float(cal["paper_domain.k_min_n_per_m"]), float(cal["paper_domain.k_max_n_per_m"]), 16)
    ph = np.linspace(float(cal["paper_domain.h_b_min_m"]), float(cal["paper_domain.h_b_max_m"]), 16)
    k2, h2, r2 = run_grid(model, ground, setup, pk, ph, progress=False)
    paper = HeightMap(PAPER_COEFFICIENTS).predict(k2, h2)
    wide = fit_height_map(k2, h2, r2.rise_m)
    out = {
        "ours_m": [float(np.nanmin(r2.rise_m)), float(np.nanmax(r2.rise_m))],
        "paper_map_m": [float(paper.min()), float(paper.max())], "quadratic_r_squared": float(wide.r_squared)}
    print(f"  paper domain (k {pk[0]:.0f}-{pk[-1]:.0f}, h_B {ph[0]:.2f}-{ph[-1]:.2f}): ours "
          f"{np.nanmin(r2.rise_m):.3f}-{np.nanmax(r2.rise_m):.3f} m, paper's map "
          f"{paper.min():.3f}-{paper.max():.3f} m, "
          f"quadratic fit there R^2 = {wide.r_squared:.5f}")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    args = _args(argv)
    try:
        robot_path = args.robot or config_path("robot.yaml")
        cal_path = args.calibration or config_path("calibration.yaml")
        robot = load_parameters(robot_path)
        cal = load_parameters(cal_path, NODE)
        model = RobotModel.from_parameters(robot)
        setup = takeoff_setup_from_parameters(robot, cal)
        ground = ground_from_parameters(cal)
        k_values = np.linspace(float(cal["grid.k_min_n_per_m"]), float(cal["grid.k_max_n_per_m"]),
                               args.k_count or int(cal["grid.k_count"]))
        h_values = np.linspace(float(cal["grid.h_b_min_m"]), float(cal["grid.h_b_max_m"]),
                               args.h_b_count or int(cal["grid.h_b_count"]))
    except (ConfigError, KeyError, ValueError) as err:
        print(f"hop-calibrate: {err}", file=sys.stderr)
        return 2
    output = args.output or (parameter_files(robot_path)[0].parent / "height_map.yaml")
    n = k_values.size * h_values.size
    print(f"hop-calibrate: {n} takeoffs, k {k_values[0]:.0f}-{k_values[-1]:.0f} N/m, "
          f"h_B {h_values[0]:.3f}-{h_values[-1]:.3f} m, dt {setup.dt_s * 1e3:.2f} ms")
    t0 = time.perf_counter()
    k, h_b, result = run_grid(model, ground, setup, k_values, h_values)
    wall = time.perf_counter() - t0
    failed = int((~result.lifted).sum())
    provenance = _provenance(robot_path, cal_path, n, failed, wall, k_values, h_values, model, setup, ground)
    try:
        height_map = grid_height_map(k_values, h_values, result.rise_m.reshape(h_values.size, k_values.size),
                                     provenance)
    except ValueError as err:
        print(f"hop-calibrate: {err}", file=sys.stderr)
        return 1
    print(f"  {n - failed} takeoffs lifted off ({failed} did not) in {wall:.1f} s")
    _print_fit(height_map, result, model)
    if not args.no_paper_domain:
        provenance["paper_domain"] = _paper_domain(model, ground, setup, cal)
    write_height_map(output, height_map, provenance)
    print(f"  wrote {output}")
    if args.plot:
        plot(args.plot, k, h_b, result.rise_m, height_map.with_form("quadratic"))
        print(f"  wrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
