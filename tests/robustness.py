#!/usr/bin/env python3
"""make robustness: the unchanged controller (robot.yaml, height_map.yaml) on plants it does not know.

    python tests/robustness.py [--jobs 1] [--duration 33] [--out docs/robustness.md] [--only NAME,...]
                               [--adaptation relative,rls --compare-out docs/adaptation.md]

One tracking scenario per plant, through launch/sim.py in lockstep (the same nodes, topics and
timing as `make demo`): 0.5 m on a 0.48 m stool, the stool removed at 4 s, then targets 0.3, 0.65,
0.4 and 0.55 m. Each plant is config/sim.yaml with its trunk, links and friction set to robot.yaml's
(the nominal plant) and one thing changed. Per plant: hops, touchdowns the planner declared while
the simulator's toe was in the air, falls, the worst true error from the 3rd hop of each segment,
and the worst |measured - true| summit (hops whose stance or flight saw the ground move excluded:
there the estimate cannot know). "In the air": the toe more than 2 mm above the ground when the
planner declares touchdown (hop_sim.dynamics.IN_AIR_CLEARANCE_M). Each run gets a ROS_DOMAIN_ID
of its own and the loopback-only discovery.
Exit code 0 only if every row meets the goal (no touchdown in the air, no fall, <= 2 cm from the
3rd hop, estimate within 1 cm).

--adaptation relative,rls runs every plant once per planner.adaptation (an overlay on robot.yaml)
and writes --compare-out: per plant and adaptation, the hops to settle after a target change (the
most over the changes) and the worst true error from the 2nd hop after one (goal: 2 cm). With
several adaptations the exit code says only whether every run completed.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import yaml

REPO = Path(__file__).resolve().parent.parent
CONFIG = REPO / "config"
KEEP = REPO / "build" / "robustness"   # every run's log and report, kept after the sweep
TARGETS = "0.5@0,0.3@9,0.65@15,0.4@21,0.55@27"
GROUNDS = "0.48@0,0@4"
TOL_M, EST_TOL_M = 0.02, 0.01
LINK_MASSES = ("thigh_kg", "shank_kg", "crank_kg", "coupler_kg")
LINK_INERTIAS = ("thigh_inertia_kgm2", "shank_inertia_kgm2", "crank_inertia_kgm2", "coupler_inertia_kgm2")

Params = dict[str, Any]


def _scale_links(factor: float) -> Callable[[Params], None]:
    def apply(p: Params) -> None:
        for name in LINK_MASSES + LINK_INERTIAS:
            p["links"][name] = p["links"][name] * factor
    return apply


def _trunk(factor: float) -> Callable[[Params], None]:
    def apply(p: Params) -> None:
        p["mass"]["trunk_kg"] = p["mass"]["trunk_kg"] * factor
    return apply


def _friction(factor: float) -> Callable[[Params], None]:
    def apply(p: Params) -> None:
        p["rail"]["friction_n"] *= factor
        p["actuator"]["viscous_friction_nms_per_rad"] *= factor
        p["actuator"]["static_friction_nm"] *= factor
    return apply


def _set(section: str, name: str, value: Any) -> Callable[[Params], None]:
    def apply(p: Params) -> None:
        p[section][name] = value
    return apply


def _mujoco(**values: Any) -> Callable[[Params], None]:
    """MuJoCo's leg (sim.engine mujoco: its own ball foot, contact and friction), mujoco.* changed."""
    def apply(p: Params) -> None:
        p["sim"]["engine"] = "mujoco"
        p["mujoco"].update(values)
    return apply


def _all(*changes: Callable[[Params], None]) -> Callable[[Params], None]:
    def apply(p: Params) -> None:
        for change in changes:
            change(p)
    return apply


#: name -> (what differs from the nominal plant, the change)
PLANTS: dict[str, tuple[str, Callable[[Params], None]]] = {
    "nominal": ("the plant is robot.yaml's model", lambda p: None),
    "sim.yaml": ("trunk +10 %, friction +30 % (make demo's plant)", _all(_trunk(1.1), _friction(1.3))),
    "links x0": ("massless links (the point-mass leg)", _scale_links(0.0)),
    "links x0.5": ("link masses and inertias x 0.5", _scale_links(0.5)),
    "links x1.5": ("link masses and inertias x 1.5", _scale_links(1.5)),
    "trunk -10 %": ("trunk mass x 0.9", _trunk(0.9)),
    "trunk +10 %": ("trunk mass x 1.1", _trunk(1.1)),
    "friction +30 %": ("rail and joint friction x 1.3", _friction(1.3)),
    "noise": ("velocity noise 0.05 rad/s, angle noise 0.0005 rad",
              _all(_set("sim", "velocity_noise_rad_s", 0.05), _set("sim", "encoder_noise_rad", 0.0005))),
    "ground 1e4": ("ground stiffness 1e4 N/m", _set("ground", "stiffness_n_per_m", 1.0e4)),
    "ground 1e6": ("ground stiffness 1e6 N/m", _set("ground", "stiffness_n_per_m", 1.0e6)),
    "delay +1": ("one more control period of command delay", _set("sim", "command_delay_periods", 1)),
    # MuJoCo's leg (hop_sim/mujoco_plant.py): its own contact (a 25 mm ball foot, solref time constant
    # 5 ms), Coulomb friction on the rail (frictionloss), damped passive hinges: not the model the map
    # and the estimate were made on
    "mujoco": ("MuJoCo's leg: ball foot, MuJoCo's soft contact, rail and joint friction", _mujoco()),
    "mujoco +10 % / +30 %": ("MuJoCo: trunk +10 %, rail and joint friction and damping +30 %",
                             _all(_mujoco(passive_damping_nms_per_rad=0.013), _trunk(1.1), _friction(1.3))),
    "mujoco noise + soft": ("MuJoCo: velocity noise 0.05 rad/s, soft ground (time constant 20 ms)",
                           _all(_mujoco(contact_timeconst_s=0.02), _set("sim", "velocity_noise_rad_s", 0.05))),
    "mujoco stiff": ("MuJoCo: stiff ground (time constant 2 ms)", _mujoco(contact_timeconst_s=0.002)),
    "mujoco links x1.5": ("MuJoCo: link masses and inertias x 1.5", _all(_mujoco(), _scale_links(1.5))),
}


def _file_stem(name: str) -> str:
    """A plant's (or an adaptation's) name as a file name: + and - spelt out ("trunk -10 %" and
    "trunk +10 %" apart), every other character but letters and digits a dash."""
    return "".join(c if c.isalnum() else {"+": "plus", "-": "minus"}.get(c, "-") for c in name)


def plant_names(ap: argparse.ArgumentParser, only: str) -> list[str]:
    """--only's comma-separated plant names (all without it); an unknown one is a usage error."""
    names = [n.strip() for n in only.split(",") if n.strip()] or list(PLANTS)
    unknown = [n for n in names if n not in PLANTS]
    if unknown:
        ap.error(f"unknown plants {unknown}; known: {list(PLANTS)}")
    return names


def nominal_plant() -> dict:
    """sim.yaml with the model parts (masses, links, friction) of robot.yaml."""
    sim = yaml.safe_load((CONFIG / "sim.yaml").read_text())
    robot = yaml.safe_load((CONFIG / "robot.yaml").read_text())
    s, r = sim["/**"]["ros__parameters"], robot["/**"]["ros__parameters"]
    s["mass"] = copy.deepcopy(r["mass"])
    s["links"] = copy.deepcopy(r["links"])
    s["rail"] = copy.deepcopy(r["rail"])
    for name in ("viscous_friction_nms_per_rad", "static_friction_nm"):
        s["actuator"][name] = r["actuator"][name]
    return sim


def plant_file(name: str, directory: Path) -> Path:
    doc = nominal_plant()
    PLANTS[name][1](doc["/**"]["ros__parameters"])
    path = directory / (_file_stem(name) + ".yaml")
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def row_from_report(report: dict, grounds: list[tuple[float, float]]) -> dict:
    hops = report["hops"]
    # where the simulator's truth saw the ground move (the schedule's time is when the scenario
    # meant to send it: on a loaded machine the sim got it a hop later)
    moves = report.get("ground_moves_s") or [[t, t] for t, _ in grounds if t > 0.0]

    def ground_moved(i: int) -> bool:   # between the landing before this hop's stance and its own landing
        start = hops[i - 1]["t_landing_s"] if i > 0 else 0.0
        return any(start < b and a <= hops[i]["t_landing_s"] for a, b in moves)

    est = [h["measured_m"] - h["true_m"] for i, h in enumerate(hops)
           if math.isfinite(h["true_m"]) and not ground_moved(i)]
    segs = [s for s in report["segments"] if s["hops"] >= 3]
    worst_true = max((s["max_true_error_from_hop3_m"] for s in segs), default=math.nan)
    diag = report["sim_diagnostics"]
    return {"hops": len(hops), "touchdowns_in_air": int(diag.get("touchdowns_in_air", "-1")),
            "falls": int(diag["falls"]), "segments": len(segs), "worst_true_error_m": worst_true,
            "worst_estimate_error_m": max(abs(e) for e in est) if est else math.nan,
            "mean_estimate_error_m": sum(est) / len(est) if est else math.nan}


def adaptation_metrics(report: dict) -> dict:
    """Over the target changes: the most hops to settle, the worst true error from the 2nd hop."""
    segs = [s for s in report["segments"] if s["label"].startswith("target") and s["hops"] >= 2]
    settle = [s["settled_at_hop"] for s in segs]
    return {"changes": len(segs),
            "settle_hops": max((x for x in settle if x is not None), default=math.nan) if None not in settle else None,
            "worst_from_hop2_m": max((s["max_true_error_from_hop2_m"] for s in segs), default=math.nan)}


def meets_goal(row: dict) -> bool:
    return (row["touchdowns_in_air"] == 0 and row["falls"] == 0 and row["segments"] >= 5
            and row["worst_true_error_m"] <= TOL_M and row["worst_estimate_error_m"] <= EST_TOL_M)


def _keep(key: tuple[str, str], log: Path, report: Path) -> None:
    """Each run's log and report into KEEP (the work directory goes at the end): a row that
    misses its goal can be looked into afterwards."""
    KEEP.mkdir(parents=True, exist_ok=True)
    stem = "_".join(_file_stem(part) for part in key)
    for path, suffix in ((log, ".log"), (report, ".json")):
        if path.is_file():
            shutil.copyfile(path, KEEP / f"{stem}{suffix}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="robustness.py", description=__doc__.splitlines()[0])
    # one run at a time: two saturated both CPUs (96-99 % busy) and their scenarios fell behind the
    # sim (a ground change sent a hop late, truth and reports lost at the end of a run)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--duration", type=float, default=33.0)
    ap.add_argument("--out", default=str(REPO / "docs" / "robustness.md"))
    ap.add_argument("--only", default="", help="comma-separated plant names (default: all)")
    ap.add_argument("--domain-base", type=int, default=int(os.environ.get("HOP_ROBUSTNESS_DOMAIN", "140")))
    ap.add_argument("--adaptation",
                    default=str(yaml.safe_load((CONFIG / "robot.yaml").read_text())["/**"]["ros__parameters"]
                                                ["planner"]["adaptation"]),
                    help="planner.adaptation values, comma-separated (default: robot.yaml's)")
    ap.add_argument("--compare-out", default=str(REPO / "docs" / "adaptation.md"),
                    help="with several --adaptation: the comparison table")
    args = ap.parse_args(argv)
    adaptations = [a.strip() for a in args.adaptation.split(",") if a.strip()]
    from hop_height.adaptation import ADAPTATIONS
    if not adaptations or any(a not in ADAPTATIONS for a in adaptations):
        ap.error(f"--adaptation: choose from {ADAPTATIONS}")
    names = plant_names(ap, args.only)
    from hop_sim.schedule import parse_schedule
    grounds = parse_schedule(GROUNDS)
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")}
    t0 = time.monotonic()
    rows: dict[tuple[str, str], dict] = {}
    with tempfile.TemporaryDirectory(prefix="hop-robustness-") as tmp:
        work = Path(tmp)
        overlays = {}
        for a in adaptations:
            overlays[a] = work / f"adaptation_{a}.yaml"
            overlays[a].write_text(yaml.safe_dump({"/**": {"ros__parameters": {"planner": {"adaptation": a}}}}))
        pending = list(enumerate((name, a) for a in adaptations for name in names))
        running: list[tuple[tuple[str, str], subprocess.Popen, Path, Path]] = []
        try:
            while pending or running:
                while pending and len(running) < max(1, args.jobs):
                    i, key = pending.pop(0)
                    name, adaptation = key
                    report, log = work / f"report{i}.json", work / f"log{i}.txt"
                    cmd = [sys.executable, str(REPO / "launch" / "sim.py"), "--lockstep", "--duration",
                           str(args.duration),
                           "--targets", TARGETS, "--grounds", GROUNDS, "--report", str(report),
                           "--sim-params", str(plant_file(name, work)), "--domain-id", str(args.domain_base + i % 60),
                           "--robot-params", f"{CONFIG / 'robot.yaml'},{overlays[adaptation]}", "--timeout", "900"]
                    with log.open("w") as out:
                        running.append((key, subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env),
                                        report, log))
                for entry in list(running):
                    key, proc, report, log = entry
                    if proc.poll() is None:
                        continue
                    running.remove(entry)
                    _keep(key, log, report)
                    if proc.returncode == 0 and report.is_file():
                        data = json.loads(report.read_text())
                        rows[key] = {**row_from_report(data, grounds), **adaptation_metrics(data)}
                    else:
                        rows[key] = {"error": f"exit {proc.returncode}: " + log.read_text()[-600:]}
                    print(f"robustness: {key}: {rows[key]}", flush=True)
                time.sleep(0.2)
        finally:
            for _, proc, _, _ in running:   # only what this script started, by PID
                if proc.poll() is None:
                    proc.terminate()
                    try:
                        proc.wait(timeout=30)
                    except subprocess.TimeoutExpired:
                        proc.kill()
                        proc.wait()
    wall = time.monotonic() - t0
    lines = [f"Measured by `make robustness` ({len(names)} plants, {args.duration:.0f} s each, {wall:.0f} s wall): "
             f"targets {TARGETS}, ground {GROUNDS} (value@s). Goal: no touchdown in the air, no fall, within "
             f"{TOL_M * 100:.0f} cm from the 3rd hop, estimate within {EST_TOL_M * 100:.0f} cm of the true rise.", "",
             "| plant | differs from robot.yaml | hops | touchdowns in the air | falls | worst true error from hop 3 "
             "[mm] "
             "| mean estimate - true [mm] | worst \\|estimate - true\\| [mm] | goal |",
             "|---|---|---|---|---|---|---|---|---|"]
    ok = True
    for name in names:
        row = rows.get((name, adaptations[0]), {"error": "not run"})
        if "error" in row:
            ok = False
            lines.append(f"| {name} | {PLANTS[name][0]} | run failed | | | | | | no |")
            continue
        good = meets_goal(row)
        ok &= good
        lines.append(f"| {name} | {PLANTS[name][0]} | {row['hops']} | {row['touchdowns_in_air']} | {row['falls']} | "
                     f"{row['worst_true_error_m'] * 1000:.1f} | {row['mean_estimate_error_m'] * 1000:+.1f} | "
                     f"{row['worst_estimate_error_m'] * 1000:.1f} | "
                     f"{'yes' if good else 'no'} |")
    table = "\n".join(lines) + "\n"
    print(table)
    if args.out:
        Path(args.out).write_text("# Robustness sweep\n\n" + table)
        print(f"robustness: wrote {args.out}")
    if len(adaptations) > 1:
        compare = [f"Measured by `make adaptation` ({len(names)} plants x {len(adaptations)} adaptations, "
                   f"{args.duration:.0f} s each, {wall:.0f} s wall; targets {TARGETS}, ground {GROUNDS}). Per plant "
                   "and planner.adaptation: the most hops to settle after a target change (every later hop within "
                   f"{TOL_M * 100:.0f} cm, measured and true) and the worst true error from the 2nd hop after a change "
                   f"(goal: {TOL_M * 100:.0f} cm).", "",
                   "| plant | " + " | ".join(f"{a}: hops to settle | {a}: worst from hop 2 [mm]" for a in adaptations)
                   + " |", "|---|" + "---:|---:|" * len(adaptations)]
        for name in names:
            cells = []
            for a in adaptations:
                row = rows.get((name, a), {"error": "not run"})
                if "error" in row:
                    cells += ["failed", ""]
                else:
                    settle = "never" if row["settle_hops"] is None else f"{row['settle_hops']:.0f}"
                    cells += [settle, f"{row['worst_from_hop2_m'] * 1000:.1f}"]
            compare.append(f"| {name} | " + " | ".join(cells) + " |")
        text = "\n".join(compare) + "\n"
        print(text)
        if args.compare_out:
            Path(args.compare_out).write_text("# Height-map adaptation on the robustness plants\n\n" + text)
            print(f"robustness: wrote {args.compare_out}")
        # a comparison is a measurement: it fails only when a run did not complete
        return 0 if all("error" not in rows.get((n, a), {"error": 1}) for n in names for a in adaptations) else 1
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
