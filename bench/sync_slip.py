#!/usr/bin/env python3
"""How much SYNC time each hop's stance lost, against how far the hop missed in truth: a bag of
`launch/robot.py --emulate --record DIR` and that run's output (the emulated drives' landing
lines, hop_sim.drives_process.LANDING_LINE).

    bench/sync_slip.py BAG LOG [--targets 0.45,0.6,0.35,0.55]

The joint states' stamps are the SYNCs' bus times; a stamp interval over the 2 ms period is SYNC
time lost (the drives held their set points for the longer interval). Per hop from the 3rd of each
target (targets in their order, a hop assigned to the next one once nearer it): |true rise -
target| and the SYNC time lost from touchdown - 50 ms to liftoff + 10 ms (the phase times are the
recorder's receive times). Prints the correlation and the worst hops.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader

from hop_sim.drives_process import landings_from_log
from hop_vmc.cdr import joint_state_view

PERIOD_S = 0.002


def main() -> int:
    ap = argparse.ArgumentParser(prog="bench/sync_slip.py", description=__doc__.splitlines()[0])
    ap.add_argument("bag")
    ap.add_argument("log")
    ap.add_argument("--targets", default="0.45,0.6,0.35,0.55")
    args = ap.parse_args()
    targets = [float(t) for t in args.targets.split(",")]
    landings = landings_from_log(Path(args.log).read_text())
    stamps, phases = [], []
    with AnyReader([Path(args.bag)]) as reader:
        conns = [c for c in reader.connections if c.topic in ("/joint_states", "/hop/phase")]
        for c, t_ns, raw in reader.messages(connections=conns):
            if c.topic == "/joint_states":
                s = joint_state_view(raw).header.stamp
                stamps.append(s.sec + s.nanosec * 1e-9)
            else:
                phases.append((t_ns * 1e-9, reader.deserialize(raw, c.msgtype).data))
    js = np.array(sorted(stamps))
    gaps, at = np.diff(js), js[1:]
    rows, k, count = [], 0, 0
    for landed_s, rise_m in landings:
        touchdowns = [t for t, p in phases if p == "touchdown" and t < landed_s - 0.3]
        liftoffs = [t for t, p in phases if p == "liftoff" and t < landed_s]
        if not touchdowns or not liftoffs:
            continue
        while k + 1 < len(targets) and abs(rise_m - targets[k + 1]) < abs(rise_m - targets[k]) and count >= 3:
            k, count = k + 1, 0
        count += 1
        w = (at > touchdowns[-1] - 0.05) & (at < liftoffs[-1] + 0.01)
        lost_ms = float(np.sum(np.clip(gaps[w] - PERIOD_S, 0.0, None))) * 1e3
        if count >= 3:
            rows.append((abs(rise_m - targets[k]) * 1e3, lost_ms, float(gaps[w].max()) * 1e3 if w.any() else 0.0))
    if len(rows) < 3:
        print("fewer than three hops to judge", file=sys.stderr)
        return 2
    a = np.array(rows)
    print(f"{len(a)} hops; corr(|true - target|, SYNC time lost in stance) = "
          f"{np.corrcoef(a[:, 0], a[:, 1])[0, 1]:.2f}; "
          f"lost per stance: median {np.median(a[:, 1]):.1f} ms, max {a[:, 1].max():.1f} ms")
    for err, lost, longest in sorted(rows, reverse=True)[:8]:
        print(f"  |true - target| {err:5.1f} mm   SYNC time lost {lost:5.1f} ms   longest interval {longest:5.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
