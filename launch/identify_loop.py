#!/usr/bin/env python3
"""From recorded hops to a better height map, end to end on the simulated mismatched plant
(`make identify`):

1. record hops of the nominal controller (config/robot.yaml) on the plant of config/sim.yaml
   (10 % heavier, 30 % more friction) at two targets (launch/sim.py --lockstep --record);
2. hop-identify the bag (the plant's parameters, reported beside sim.yaml's) -> overlay.yaml;
3. hop-calibrate with robot.yaml,overlay.yaml -> a height map of the identified plant;
4. run a sequence of targets with the per-hop correction off (planner.correction_gain 0), once with
   the nominal map and once with the identified one, and report the first hop after every change.

    launch/identify_loop.py [--out build/identify] [--record-s 14] [--targets 0.5@0,0.3@6,...]

Writes into --out: bags/, identification/ (report.md, overlay.yaml, residuals.png), height_map.yaml,
calibration.yaml (the grid: config/calibration.yaml's with k from the planner's lowest stiffness,
so that the map is not extrapolated where the planner may ask), run_*.json and summary.md, which
says whether the goal (the first hop after every change within 2 cm) was met. The exit code is
0 whenever every step ran; the goal is a measurement, not a precondition.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import subprocess
import sys
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from launcher import REPO, environment, executable  # noqa: E402

CONFIG = REPO / "config"
TOLERANCE_M = 0.02
RECORD_TARGETS = "0.4@0,0.65@7"
RUN_TARGETS = "0.5@0,0.3@6,0.7@12,0.4@18,0.6@24"


def run(argv: list[str], log: Path) -> str:
    print(f"identify-loop: {' '.join(argv)}", flush=True)
    with log.open("w") as f:
        done = subprocess.run(argv, stdout=f, stderr=subprocess.STDOUT, env=environment(), timeout=1800)
    text = log.read_text()
    if done.returncode != 0:
        raise SystemExit(f"identify-loop: {argv[0]} failed ({done.returncode}); see {log}\n{text[-3000:]}")
    return text


def sim(out: Path, name: str, robot_params: str, duration_s: float, targets: str, record: bool) -> dict:
    report = out / f"run_{name}.json"
    argv = [sys.executable, str(REPO / "launch/sim.py"), "--lockstep", "--compose", "--duration", str(duration_s),
            "--targets", targets, "--robot-params", robot_params, "--report", str(report)]
    if record:
        argv += ["--record", str(out / "bags")]
    text = run(argv, out / f"run_{name}.log")
    result = json.loads(report.read_text())
    if record:
        result["bag"] = re.search(r"launcher: recording into (\S+)", text).group(1)
    return result


def first_hops(result: dict, targets: str) -> list[tuple[float, float, float]]:
    """(change time, target, true rise of the first hop whose bottom came after the change)."""
    out = []
    for item in targets.split(","):
        value, at = (float(x) for x in item.split("@"))
        after = [h for h in result["hops"] if h["t_bottom_s"] > at + 1e-9]
        if after:
            h = after[0]
            out.append((at, value, h["true_m"] if math.isfinite(h["true_m"]) else h["measured_m"]))
    return out


def committed_text(lines: list[str]) -> str:
    """The summary as docs/ keeps it: paths relative to the repository, and the report's pictures
    named, not linked (they stay in --out, which is not committed)."""
    text = "\n".join(lines).replace(f"{REPO}/", "")
    text = re.sub(r"!\[([^\]]*)\]\(([^)]+)\)", r"(\1: \2 in the --out folder)", text)
    return text.rstrip("\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "build/identify"))
    ap.add_argument("--record-s", type=float, default=14.0, help="sim seconds recorded for the identification")
    ap.add_argument("--targets", default=RUN_TARGETS, help="the targets of the comparison runs, value@s,...")
    ap.add_argument("--doc", default="", help="also write the summary here, with the command and the date (make "
                                             "identify: docs/identify_results.md)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    robot = str(CONFIG / "robot.yaml")
    recorded = sim(out, "record", robot, args.record_s, RECORD_TARGETS, record=True)
    ident = out / "identification"
    print(run(executable("hop_sim", "hop-identify") + [recorded["bag"], "--out", str(ident), "--truth",
                                                           str(CONFIG / "sim.yaml")], out / "identify.log"))
    overlay = ident / "overlay.yaml"
    base = yaml.safe_load((CONFIG / "calibration.yaml").read_text())
    grid = base["hop_calibrate"]["ros__parameters"]["grid"]
    robot_values = yaml.safe_load((CONFIG / "robot.yaml").read_text())["/**"]["ros__parameters"]
    grid["k_min_n_per_m"] = float(robot_values["takeoff_vmc"]["min_k_n_per_m"])
    (out / "calibration.yaml").write_text(yaml.safe_dump(base, sort_keys=False))
    height_map = out / "height_map.yaml"
    print(run(executable("hop_sim", "hop-calibrate") + ["--robot", f"{robot},{overlay}", "--calibration",
                                                         str(out / "calibration.yaml"), "--output", str(height_map),
                                                         "--no-paper-domain"], out / "calibrate.log")[-600:])
    open_loop = {"/**": {"ros__parameters": {"planner": {"adaptation": "relative", "correction_gain": 0.0}}}}
    (out / "open_loop.yaml").write_text(yaml.safe_dump(open_loop))
    with_map = {"/**": {"ros__parameters": {"planner": {"adaptation": "relative", "correction_gain": 0.0,
                                                         "height_map_file": str(height_map)}}}}
    (out / "identified_map.yaml").write_text(yaml.safe_dump(with_map))
    duration = float(args.targets.split(",")[-1].split("@")[1]) + 6.0
    runs = {"nominal model and map": sim(out, "nominal", f"{robot},{out / 'open_loop.yaml'}", duration, args.targets,
                                         record=False),
            "identified model and map": sim(out, "identified", f"{robot},{overlay},{out / 'identified_map.yaml'}",
                                            duration, args.targets, record=False)}
    lines = ["# From the bags to a better height map (`make identify`)", "",
             "Per-hop correction off (`planner.correction_gain` 0); the first hop after every target change, its "
             f"true rise against the target (goal: within {TOLERANCE_M * 100:.0f} cm).", "",
             "| run | " + " | ".join(f"{v:.2f} m at {t:g} s" for t, v, _ in first_hops(next(iter(runs.values())),
                                                                                   args.targets)) + " | worst |",
             "|---|" + "---:|" * (len(args.targets.split(",")) + 1)]
    verdict = ""
    for label, result in runs.items():
        hops = first_hops(result, args.targets)
        errors = [rise - target for _, target, rise in hops]
        worst = max(abs(e) for e in errors)
        lines.append(f"| {label} | " + " | ".join(f"{1000 * e:+.0f} mm" for e in errors) + f" | {1000 * worst:.0f} mm "
                                                                                           f"|")
        if label.startswith("identified"):
            met = worst <= TOLERANCE_M and len(hops) == len(args.targets.split(","))
            verdict = (f"Goal ({TOLERANCE_M * 100:.0f} cm on the first hop after every change, identified): "
                       f"{'met' if met else 'not met'}, worst {1000 * worst:.1f} mm.")
    lines += ["", verdict, "", (ident / "report.md").read_text()]
    (out / "summary.md").write_text("\n".join(lines))
    if args.doc:   # the committed copy: what make identify measured, and when
        command = " ".join(["launch/identify_loop.py", *sys.argv[1:]])
        Path(args.doc).write_text(f"{lines[0]} (generated)\n\nWritten by `make identify` (`{command}`) on "
                                  f"{time.strftime('%Y-%m-%d %H:%M')}; do not edit by hand. What it does: "
                                  f"[identification.md](identification.md).\n"
                                  + committed_text(lines[1:]) + "\n")
    print("\n".join(lines[:8 + len(runs)]))
    print(f"\nsummary: {out / 'summary.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
