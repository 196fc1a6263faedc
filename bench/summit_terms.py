#!/usr/bin/env python3
"""Which term of the summit estimate removes how much of its error, plant by plant.

    .venv/bin/python bench/summit_terms.py [--duration 33] [--jobs 2] [--out docs/summit_terms.md] [--only NAME,...]

Every plant of make robustness (tests/robustness.py, MuJoCo's rows included) in the core's offline
closed loop (hop_sim.closed_loop: the same planner and VMC, no ROS, the same scenario), once per
estimator: 'asymmetric' (the trunk's ballistic arc), 'com' (the leg's centre of mass on it, its
offset below the hip from the encoders), 'com' with summit.rail_online (the rail's friction learnt
from the flight time and the COM's liftoff speed). Per plant and estimator: the mean and the worst
estimate - true rise [mm] from the 3rd hop (the hop the ground moved under left out), the mean
standard error the planner reported with them, and how many errors were within twice theirs. A
second table splits the error: the liftoff's dating (the planner's liftoff time - the true last
touch, d) and what is left of the error with the dating's first-order part taken out (estimate -
true + v d, v the trunk's true speed there: a liftoff dated d late counts the rise from v d higher).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))

VARIANTS = (("asymmetric", False), ("com", False), ("com", True))


def _name(variant: tuple[str, bool]) -> str:
    return variant[0] + (" + rail" if variant[1] else "")


def run_plant(name: str, variant: tuple[str, bool], duration_s: float) -> dict:
    """One plant, one estimator: est - true per hop from the 3rd, and the reported standard errors."""
    from hop_height.contact import ContactParams
    from hop_height.height_map import load_height_map
    from hop_height.planner_params import planner_params_from_parameters
    from hop_height.report import HOP_REPORT_FIELDS
    from hop_sim.closed_loop import run_closed_loop, true_rise_before
    from hop_sim.node import NODE_NAME, SIM_PREFIXES, SIM_SPECS, SimParams
    from hop_sim.schedule import parse_schedule
    from hop_vmc.config import RobotModel, config_path, load_parameters
    from hop_vmc.ros_common import node_values

    import robustness

    with tempfile.TemporaryDirectory() as tmp:
        path = robustness.plant_file(name, Path(tmp))
        sim = SimParams.from_values(node_values(SIM_SPECS, SIM_PREFIXES, load_parameters(path, NODE_NAME)))
    robot = dict(load_parameters(config_path("robot.yaml")))
    robot["planner.estimator"], robot["summit.rail_online"] = variant
    controller = RobotModel.from_parameters(robot)
    params = planner_params_from_parameters(robot, load_height_map())
    grounds = parse_schedule(robustness.GROUNDS)
    ground0 = next(v for t, v in grounds if t == 0.0)
    trace = run_closed_loop(sim.plant, controller, params, replace(sim.ground, height_m=ground0), duration_s,
                            dt_s=sim.dt_s, target_schedule=parse_schedule(robustness.TARGETS),
                            ground_schedule=[g for g in grounds if g[0] > 0.0],
                            initial_hip_m=ground0 + sim.initial_hip_m, contact=ContactParams(), sensing=sim.sensing,
                            extra_delay_periods=sim.command_delay_periods, mujoco=sim.mujoco)
    moves = [t for t, _ in grounds if t > 0.0]
    errors, stds, last_landing, seen, dating, rest = [], [], 0.0, 0, [], []
    t_s, z = np.array(trace.t_s), np.array(trace.hip_world_m)
    speed = np.gradient(z, t_s)
    targets = [t for t, _ in parse_schedule(robustness.TARGETS)]
    for report, t in zip(trace.reports, trace.report_t_s):
        hop = dict(zip(HOP_REPORT_FIELDS, report))
        moved = any(last_landing < m <= hop["t_landing_s"] for m in moves)
        changed = any(last_landing < c <= hop["t_landing_s"] for c in targets + moves)
        seen = 1 if changed else seen + 1
        last_landing = hop["t_landing_s"]
        true = true_rise_before(trace, t)
        if seen >= 3 and not moved and math.isfinite(true):
            errors.append(hop["measured_m"] - true)
            stds.append(hop["summit_std_m"])
            touchdowns = [a for a, _ in trace.apexes if a <= t + 1e-9]
            lo = max((a for a in trace.liftoffs_s if touchdowns and a < touchdowns[-1]), default=math.nan)
            d = hop["t_liftoff_s"] - lo
            dating.append(d)
            rest.append(errors[-1] + float(np.interp(lo, t_s, speed)) * d)
    e, sd = np.array(errors) * 1000.0, np.array(stds) * 1000.0
    d_ms, r_mm = np.array(dating) * 1000.0, np.array(rest) * 1000.0
    return {"hops": len(e), "mean_mm": float(e.mean()) if len(e) else math.nan,
            "worst_mm": float(np.abs(e).max()) if len(e) else math.nan,
            "std_mm": float(np.nanmean(sd)) if len(sd) else math.nan,
            "within_2std": float(np.mean(np.abs(e) <= 2.0 * sd)) if len(e) else math.nan,
            "dating_ms": ((float(np.median(d_ms)), float(np.percentile(np.abs(d_ms), 90))) if len(d_ms)
                          else (math.nan,) * 2),
            "rest_mm": (float(r_mm.mean()), float(r_mm.std())) if len(r_mm) else (math.nan,) * 2}


def main(argv: list[str] | None = None) -> int:
    import robustness

    ap = argparse.ArgumentParser(prog="summit_terms.py", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=33.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(REPO / "docs" / "summit_terms.md"))
    ap.add_argument("--only", default="", help="comma-separated plant names (default: all)")
    args = ap.parse_args(argv)
    names = robustness.plant_names(ap, args.only)
    jobs = [(n, v) for n in names for v in VARIANTS]
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        results = dict(zip(jobs, pool.map(run_plant, *zip(*jobs), [args.duration] * len(jobs))))
    head = " | ".join(f"{_name(v)}: mean / worst [mm] (std [mm], within 2 std)" for v in VARIANTS)
    lines = [f"Measured by `.venv/bin/python bench/summit_terms.py` (the make robustness plants and scenario, "
             f"{args.duration:.0f} s each, in the offline closed loop): summit estimate - true rise from the 3rd "
             "hop of each segment, mean / worst, the mean standard error the planner reported and how many hops' "
             "errors were within twice theirs.", "",
             f"| plant | {head} |", "|---|" + "---|" * len(VARIANTS)]
    for n in names:
        cells = [f"{r['mean_mm']:+.1f} / {r['worst_mm']:.1f} ({r['std_mm']:.1f}, {100 * r['within_2std']:.0f} %)"
                 for r in (results[(n, v)] for v in VARIANTS)]
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    split = VARIANTS[:2]
    lines += ["", "The liftoff's dating d (median / 90 % of |d| [ms]) and the error with its part taken out "
              "(estimate - true + v d: mean (sd) [mm]):", "",
              "| plant | " + " | ".join(f"{_name(v)}: d [ms] | {_name(v)}: rest [mm]" for v in split) + " |",
              "|---|" + "---|" * (2 * len(split))]
    for n in names:
        cells = []
        for r in (results[(n, v)] for v in split):
            cells += [f"{r['dating_ms'][0]:+.2f} / {r['dating_ms'][1]:.2f}",
                      f"{r['rest_mm'][0]:+.1f} ({r['rest_mm'][1]:.1f})"]
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    table = "\n".join(lines) + "\n"
    print(table)
    if args.out:
        Path(args.out).write_text("# The summit estimate's terms, plant by plant\n\n" + table)
        print(f"summit_terms: wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
