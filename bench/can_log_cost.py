#!/usr/bin/env python3
"""What the CAN log costs the loop (issue 24): launch/robot.py --emulate --record with and without
its CAN log (--no-can-log), alternated, the loop's sample-to-command latency and each process's CPU
measured as make bench does (bench/run.py), the same window after the same warm-up. At the end the
pairs' p99 ratios (with / without): their median and a bootstrap 90 % interval of the median, so a
cost is read against the run-to-run spread rather than from one pair.

    .venv/bin/python bench/can_log_cost.py [--seconds 30] [--pairs 2]
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy as np  # noqa: E402

from hop_vmc.realtime import cpu_shares, cpu_ticks  # noqa: E402

from run import OUT, REPO, measured_loop, params_file  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(prog="bench/can_log_cost.py", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--pairs", type=int, default=2)
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE=os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"))
    p99: dict[tuple[int, bool], float] = {}
    for pair in range(args.pairs):
        for label, extra in (("without the CAN log", ["--no-can-log"]), ("with the CAN log", [])):
            tag = f"canlog_{pair}_{'on' if not extra else 'off'}"
            timing = OUT / f"{tag}.npz"
            timing.unlink(missing_ok=True)
            bags = OUT / f"{tag}_bags"
            shutil.rmtree(bags, ignore_errors=True)
            drv = params_file(REPO / "config" / "driver.yaml", OUT / f"driver_{tag}.yaml",
                              {"bench.timing_file": str(timing)})
            ticks0 = cpu_ticks()
            try:
                stats = measured_loop("robot.py", ["--emulate", "--targets", "0.5@0", "--driver-params", str(drv),
                                                   "--record", str(bags), *extra], env, timing, args.seconds, tag)
            except (RuntimeError, OSError) as err:   # a run that faulted or fell before its window ended
                print(f"{label}: ended early, not measured ({err}; see {OUT / (tag + '.log')})", flush=True)
                continue
            p99[(pair, not extra)] = stats["latency_p99_ms"]
            steal = (cpu_shares(ticks0, cpu_ticks()) or {}).get("steal", float("nan"))
            print(f"{label}: sample to command p50 {stats['latency_p50_ms']:.2f} ms, p99 "
                  f"{stats['latency_p99_ms']:.2f} ms, misses {stats['deadline_miss_pct']:.2f} %, steal "
                  f"{100 * steal:.1f} %, CPU "
                  + ", ".join(f"{n} {v:.0f} %" for n, v in stats["cpu_pct"].items()), flush=True)
    summarize([p99[(i, True)] / p99[(i, False)] for i in range(args.pairs) if (i, True) in p99 and (i, False) in p99])
    return 0


def summarize(ratios: list[float], draws: int = 10000, seed: int = 1) -> tuple[float, float, float]:
    """(median, 5 %, 95 %) of the median of the pairs' p99 ratios (bootstrap), printed."""
    if not ratios:
        print("no complete pair", flush=True)
        return math.nan, math.nan, math.nan
    r = np.asarray(ratios)
    medians = np.median(np.random.default_rng(seed).choice(r, (draws, r.size)), axis=1)
    lo, hi = np.percentile(medians, [5.0, 95.0])
    print(f"p99 with / without the CAN log over {r.size} pairs: {np.round(r, 2).tolist()}; median "
          f"{np.median(r):.3f}, 90 % interval of the median [{lo:.3f}, {hi:.3f}]", flush=True)
    return float(np.median(r)), float(lo), float(hi)


if __name__ == "__main__":
    sys.exit(main())
