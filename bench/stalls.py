#!/usr/bin/env python3
"""make stalls: the robot path (launch/robot.py --emulate, wall-clock leg, offsets [0.3, -0.45])
quiet and with stalls of the loop's process, then of the planner's (launch/stall.py: 10-40 ms every
1-3 s, seeded), and at SCHED_FIFO 50 beside two CPU-bound processes (`rt-hogs`: the shipped
timeouts; RT throttling or the kernel's fair server must not starve the loop). Writes
docs/stalls.md (the runs' logs in build/stalls): per run the hops, how many are within 3 cm of their
target in truth from the 3rd hop of each target, the worst, how many beyond 3 cm the planner
flagged (`disturbed`), how many of them followed the drives' own stop (their set-point deadline
took a stance or takeoff current of 10 A or more to zero: a stall past 20 ms, which issue 26 item 6
asks them to end within 25 ms) and how many had the host late in their stance (a machine stall or
a SYNC the drives' stand-in took late: not the robot's), how many are within 2 cm (the quiet goal)
and how many beyond it with the host not late, falls, and whether the run ended early. A report with no true
landing within 30 ms of its landing time is a touchdown declared where the foot was not (in the air).

    bench/stalls.py [--duration 60] [--runs none,loop,planner,rt-hogs] [--seed 1] [--record] [--out DIR]

A run is none (quiet), loop, planner or both (whose process is stalled), rt (--rt-priority 50, quiet)
or rt-hogs (--rt-priority 50 beside two busy-looping processes, which this tool starts and stops by PID).

--runs none,none,none,none,none: the quiet goal five times; --record: each run records a bag too.

The truth is the emulated leg's: each landing's rise as the drives' process prints it, matched to
the planner's report of the same landing by the drives' clock (the bus's time, as the stamps).
Beside each run bench/hiccups.py counts the machine's own stalls (on each CPU a SCHED_FIFO 90 probe
pinned to it waking more than 10 ms late: on a VM, the host taking that virtual CPU), which no
priority of ours can help,
and the share of the CPUs' time the hypervisor took (steal, /proc/stat).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

from hop_height.report import hop_rows
from hop_sim.drives_process import cut_landings_from_log, landings_from_log, late_syncs_from_log
from hop_vmc.realtime import cpu_shares, cpu_ticks

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "build" / "stalls"
TARGETS = "0.45@0,0.6@15,0.35@30,0.55@45"
OFFSETS = "[0.3, -0.45]"
MATCH_S = 0.03   # a report and a landing this close are the same hop
WITHIN_M, BEYOND_M, FROM_HOP = 0.03, 0.06, 3
QUIET_M = 0.02   # the quiet goal: every hop from the 3rd of each target within 2 cm
RT_PRIORITY, HOGS = 50, 2   # the README's --rt-priority; the "beside 2 CPU-bound processes"
HICCUP_MS = 10.0            # bench/hiccups.py: a wake-up this late at SCHED_FIFO 90 is the machine's stall
CUT_A = 10.0                # a stance or takeoff current the drives' set-point deadline took to zero [A]
STANCE_GUESS_S = 0.15       # the first hop's stance before its bottom (no landing before it) [s]


def driver_params(dst: Path) -> Path:
    text = (REPO / "config" / "driver.yaml").read_text()
    dst.write_text(re.sub(r"zero_offsets_rad: \[[^\]]*\]", f"zero_offsets_rad: {OFFSETS}", text))
    return dst


def run_one(kind: str, index: int, args: argparse.Namespace, params: Path, domain: int) -> dict:
    out = Path(args.out)
    report = out / f"report_{index}_{kind}.json"
    log = out / f"log_{index}_{kind}.txt"
    cmd = [sys.executable, str(REPO / "launch" / "robot.py"), "--emulate", "--driver-params", str(params),
           "--duration", str(args.duration), "--targets", TARGETS, "--report", str(report),
           "--domain-id", str(domain), "--timeout", str(args.duration + 90)]
    if kind in ("loop", "planner", "both"):
        cmd += ["--stall", kind, "--stall-seed", str(args.seed + index)]
    elif kind in ("rt", "rt-hogs"):
        cmd += ["--rt-priority", str(RT_PRIORITY)]
    elif kind != "none":
        raise SystemExit(f"bench/stalls.py: unknown run {kind!r}")
    if args.record:
        cmd += ["--record", str(out / "bags")]
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE=os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"))
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: "
                                                    "pass"]) for _ in range(HOGS if kind == "rt-hogs" else 0)]
    machine = out / f"hiccups_{index}_{kind}.json"
    probe = subprocess.Popen([sys.executable, str(REPO / "bench" / "hiccups.py"), "--out", str(machine),
                              "--gap-ms", str(HICCUP_MS)])
    ticks0 = cpu_ticks()
    try:
        with log.open("w") as fh:
            code = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env).returncode
    finally:
        cpus = cpu_shares(ticks0, cpu_ticks())
        for hog in hogs:   # ours, by PID
            hog.kill()
            hog.wait()
        probe.send_signal(signal.SIGINT)
        probe.wait()
    text = log.read_text()
    probed = json.loads(machine.read_text()) if machine.exists() else {}
    hiccups = probed.get("gaps", [])
    # the host's own lateness, in the bus's clock: the machine's stalls (each [end - length, end]) and
    # the SYNCs the stand-in for the drives took late
    host = [(probed["start_time_s"] + t - ms * 1e-3, probed["start_time_s"] + t) for t, ms, *_ in hiccups
            if "start_time_s" in probed] + [(c - lag, c) for c, lag in late_syncs_from_log(text)]
    # a leg that lands unpowered after the run (the driver disables the drives at its end) is no fall
    end = min((i for i in (text.find("shutdown: zero currents"), text.find("drives disabled, bus closed")) if i >= 0),
              default=len(text))
    running = text[:end]
    hops = json.loads(report.read_text())["hops"] if report.exists() else []
    ended = json.loads(report.read_text()).get("ended") if report.exists() else None
    rows, target, count, landed = [], None, 0, None
    cuts = cut_landings_from_log(running, CUT_A)
    for h in hop_rows(hops, landings_from_log(text), MATCH_S):
        count = count + 1 if h.target_m == target else 1
        target = h.target_m
        # its stance: from the landing before to as long after the bottom as the bottom came after it
        start = landed if landed is not None else h.t_bottom_s - STANCE_GUESS_S
        stance = (start, 2.0 * h.t_bottom_s - start)
        rows.append({"n": count, "target": target, "true": h.true_m, "disturbed": h.disturbed,
                     "cut": any(abs(c - h.t_landing_s) <= MATCH_S for c in cuts),
                     "host": any(a <= stance[1] and b >= stance[0] for a, b in host)})
        landed = h.t_landing_s
    judged = [r for r in rows if r["n"] >= FROM_HOP and r["true"] == r["true"]]
    errors = [abs(r["true"] - r["target"]) for r in judged]
    beyond3 = [r for r, e in zip(judged, errors) if e > WITHIN_M]
    beyond2 = [r for r, e in zip(judged, errors) if e > QUIET_M]
    return {"kind": kind, "exit": code, "hops": len(hops), "matched": sum(r["true"] == r["true"] for r in rows),
            "judged": len(judged), "within_3cm": sum(e <= WITHIN_M for e in errors),
            "beyond_6cm": sum(e > BEYOND_M for e in errors), "worst_m": max(errors) if errors else float("nan"),
            "beyond_3cm_flagged": sum(r["disturbed"] for r in beyond3), "beyond_3cm": len(beyond3),
            "beyond_3cm_cut": sum(r["cut"] for r in beyond3), "beyond_3cm_host": sum(r["host"] for r in beyond3),
            "within_2cm": len(judged) - len(beyond2), "beyond_2cm_host": sum(r["host"] for r in beyond2),
            "flagged": sum(r["disturbed"] for r in rows), "falls": running.count("hop-emulated-drives: fall"),
            "stalls": text.count("launch/stall.py: stall"), "ended": ended["what"] if ended else "",
            "machine_stalls": len(hiccups), "machine_worst_ms": max((g[1] for g in hiccups), default=0.0),
            "steal": cpus["steal"] if cpus else float("nan")}


def main() -> int:
    ap = argparse.ArgumentParser(prog="bench/stalls.py", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--runs", default="none,loop,planner,rt-hogs")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--record", action="store_true", help="record a bag of each run (launch/robot.py --record)")
    ap.add_argument("--out", default=str(OUT), help="the runs' logs, reports and bags")
    ap.add_argument("--table", default=str(REPO / "docs" / "stalls.md"), help="the table (make stalls: docs/stalls.md)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = driver_params(out / "driver_offsets.yaml")
    results = [run_one(kind, i, args, params, 140 + i) for i, kind in enumerate(args.runs.split(","))]
    lines = ["# The robot path with stalls (make stalls)", "",
             f"`bench/stalls.py --runs {args.runs}{' --record' if args.record else ''}`, "
             f"{time.strftime('%Y-%m-%d %H:%M')}, "
             f"{os.cpu_count()} CPUs.", "",
             f"`launch/robot.py --emulate`, wall-clock leg, zero offsets {OFFSETS}, targets {TARGETS}, "
             f"{args.duration:.0f} s{', recorded' if args.record else ''}, stalls 10-40 ms every 1-3 s (seed "
             f"{args.seed} + the run's index). Truth: the emulated leg's "
             f"rise of each landing; judged: hops from the {FROM_HOP}rd of each target.", "",
             "| run | stalls | hops | no landing within 30 ms | judged | within 2 cm | beyond 2 cm, host not late | "
             "within 3 cm | beyond 6 cm | worst [m] | beyond 3 cm flagged | beyond 3 cm after the drives' stop | "
             "beyond 3 cm, host late | flagged | falls | ended early | machine stalls > 10 ms (worst) | steal |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|---:|"]
    for r in results:
        share = f"{r['within_3cm']} ({100.0 * r['within_3cm'] / r['judged']:.0f} %)" if r["judged"] else "0"
        quiet = f"{r['within_2cm']} | {r['judged'] - r['within_2cm'] - r['beyond_2cm_host']}"
        lines.append(f"| {r['kind']} | {r['stalls']} | {r['hops']} | {r['hops'] - r['matched']} | {r['judged']} | "
                     f"{quiet} | {share} | {r['beyond_6cm']} | "
                     f"{r['worst_m']:.3f} | {r['beyond_3cm_flagged']} of {r['beyond_3cm']} | "
                     f"{r['beyond_3cm_cut']} of {r['beyond_3cm']} | {r['beyond_3cm_host']} of {r['beyond_3cm']} | "
                     f"{r['flagged']} | "
                     f"{r['falls']} | {r['ended'] or 'no'} | {r['machine_stalls']} ({r['machine_worst_ms']:.0f} ms) | "
                     f"{100.0 * r['steal']:.1f} % |")
    Path(args.table).write_text("\n".join(lines) + "\n")
    (out / "stalls.json").write_text(json.dumps(results, indent=1))
    print("\n".join(lines))
    print(f"\nwritten: {args.table}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
