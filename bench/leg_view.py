#!/usr/bin/env python3
"""What the leg's picture costs and how far its ground is off (docs/visualization.md).

    .venv/bin/python bench/leg_view.py [BAG]

- CPU per joint state of the trunk estimate, and per /hop/leg_markers message built (timeit);
- with a bag of make demo (default: the newest in build/demo/bags): the picture's ground at each
  touchdown, estimated from the joint states and phases as hop-analyze --animate does, beside the
  simulator's true ground (both from the first ground, the stool).
"""

from __future__ import annotations

import sys
import timeit
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time

from hop_height.analyze import phase_at, read_run
from hop_height.leg_markers import leg_shapes
from hop_height.leg_view import STANCE_PHASES, TrunkTracker, leg_measures_at, track, view_params
from hop_height.node import markers_to_msg
from hop_vmc.config import RobotModel, config_path, load_parameters

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    params = load_parameters(config_path("robot.yaml"))
    model = RobotModel.from_parameters(params)
    view = view_params(params, model)
    q, qd = np.array([0.77, -0.77]), np.array([0.1, 0.2])
    tracker = TrunkTracker(view)
    n = 20000
    per_update = timeit.timeit(lambda: tracker.update(0.1, leg_measures_at(model, q, qd), True), number=n) / n
    est = tracker.update(0.1, leg_measures_at(model, q, qd), True)
    m = 500
    per_msg = timeit.timeit(lambda: markers_to_msg(leg_shapes(model.geometry, q, est, "flight"), Time()), number=m) / m
    print(f"trunk estimate: {per_update * 1e6:.1f} us per joint state; one MarkerArray: {per_msg * 1e3:.3f} ms")
    bags = sorted(p for p in (REPO / "build/demo/bags").glob("hop_*")
                  if p.is_dir() and not p.name.endswith("-analysis"))
    bag = Path(sys.argv[1]) if len(sys.argv) > 1 else (bags[-1] if bags else None)
    if bag is None:
        print("no bag (run make demo first)")
        return
    d = read_run(bag, tuple(str(j) for j in params["joints"]))
    stance = np.array([p in STANCE_PHASES for p in phase_at(d, d.js_t)])
    _, ground, _ = track(view, model, d.js_t, d.q, d.qd, stance)
    truth_t = d.sim_time(d.truth_recv_ns)
    truth_ground = np.array([row["ground_height_m"] for row in d.truths]) if d.truths else None
    first = int(np.argmax(stance))
    print(f"{bag.name}: the picture's ground at each touchdown [m] (the truth, from the first ground)")
    for i in np.flatnonzero(stance[1:] & ~stance[:-1]) + 1:
        line = f"  t {d.js_t[i]:6.2f} s  estimate {ground[i] - ground[first]:+.3f}"
        if truth_ground is not None:
            j = min(int(np.searchsorted(truth_t, d.js_t[i])), len(truth_ground) - 1)
            k = min(int(np.searchsorted(truth_t, d.js_t[first])), len(truth_ground) - 1)
            line += f"  truth {truth_ground[j] - truth_ground[k]:+.3f}"
        print(line)


if __name__ == "__main__":
    main()
