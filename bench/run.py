#!/usr/bin/env python3
"""make bench: the 2 ms control loop across nodes, the calibration sweep and the lockstep
simulator, measured side by side in one run. Writes build/bench/results.{md,json} and, when every
part ran, docs/bench_results.md (the generated tables that docs/benchmarks.md explains).

    bench/run.py [--seconds 60] [--driver-seconds 30] [--lockstep-seconds 20] [--ivp-budget-s 150]
                 [--canlog-rounds 8] [--only loop,floor,driver,canlog,calibration,lockstep]

1. Control-loop latency (sim in real time, 500 Hz): from the sim publishing a joint state to the
   matching current command arriving back (`bench.timing_file` of the sim), p50/p99/max and deadline
   misses (the command later than the next cycle, or never), for: every node in its own process with
   rclpy's default executor (the baseline), the same with the EventsExecutor, and sim + VMC +
   planner composed in one process. Also the CPU of every process per cycle and the period jitter
   of the sim's loop.
2. What one message costs any rclpy node here (bench/dds_floor.py: a 500 Hz JointState to a raw
   EventsExecutor reader that does nothing, reliable and best effort), the floor under the CPU
   figures of 3, and the machine's speed (a Python loop) beside them.
3. The same with the CAN driver against two emulated drives and the leg in their own process
   (launch/robot.py --emulate): from the driver publishing a complete sample to the command back at
   the driver, with each node in its own process and with driver, VMC and planner composed.
   The CAN log's cost inside one such run (bench/can_log_cost.py): hop-can-log started and stopped
   on the bus, the loop's p99 with it over the p99 without, round by round.
4. The calibration sweep: the vectorised batch against a loop of scipy's solve_ivp (bench/takeoff_ivp.py).
5. Lockstep speed of sim + VMC + planner: simulated seconds per wall second, separate and composed.
Everything runs with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a domain of its own.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))
sys.path.insert(0, str(REPO / "launch"))
from hop_vmc.config import load_parameters  # noqa: E402
from hop_vmc.loop_timing import loop_stats  # noqa: E402

from launcher import cpu_s  # noqa: E402

OUT = REPO / "build" / "bench"
DOC = REPO / "docs" / "bench_results.md"
SAMPLE_S = 0.5   # the processes' CPU is read this often, so that a run that ends early still has its window
PARTS = ("loop", "floor", "driver", "canlog", "calibration", "lockstep")
PID_LINE = re.compile(r"launcher: started (\S+) \(pid (\d+)\)")
PERIOD_S = float(load_parameters(REPO / "config" / "robot.yaml")["control_period_s"])   # 2 ms
FAST_PERIOD_S = 0.001   # issue 26: the default layout at 1 kHz as well
FAST_LABEL = "the default layout at 1 kHz (control_period_s: 0.001)"
WARMUP_S = 6.0


def params_file(src: Path, dst: Path, overrides: dict[str, Any]) -> Path:
    """A copy of a parameter file with some `/**` parameters replaced (dotted names)."""
    doc = yaml.safe_load(src.read_text())
    for name, value in overrides.items():
        node = doc["/**"]["ros__parameters"]
        *path, leaf = name.split(".")
        for key in path:
            node = node.setdefault(key, {})
        node[leaf] = value
    dst.write_text(yaml.safe_dump(doc, sort_keys=False))
    return dst


def stop_all(popens: list[subprocess.Popen]) -> None:
    """SIGINT to each process we started (by its PID), then SIGKILL after 30 s."""
    for p in popens:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in popens:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


class Run:
    """One launcher run, stopped by PID (SIGINT to the launcher, which stops its nodes)."""

    def __init__(self, script: str, args: list[str], env: dict[str, str], log: Path) -> None:
        self.log = log
        self.handle = log.open("w")
        self.popen = subprocess.Popen([sys.executable, str(REPO / "launch" / script), *args], stdout=self.handle,
                                      stderr=subprocess.STDOUT, env=env, start_new_session=True)

    def pids(self) -> dict[str, int]:
        return {m.group(1): int(m.group(2)) for m in PID_LINE.finditer(self.log.read_text(errors="replace"))}

    def stop(self) -> int:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
        try:
            code = self.popen.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            code = self.popen.wait()
        for pid in self.pids().values():   # anything the launcher left behind
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.handle.close()
        return code


def measured_loop(script: str, args: list[str], env: dict[str, str], timing: Path, seconds: float,
                  name: str, period_s: float = PERIOD_S) -> dict[str, Any]:
    """Run the graph, wait for the warm-up, measure `seconds`, stop; stats of that window. A run that
    ends by itself (a fall ends it) is measured up to its end, from its start when that came in the
    warm-up (no CPU then), and the row says so (`ended_after_s`)."""
    log = OUT / f"{name}.log"
    run = Run(script, args, env, log)
    started = time.monotonic_ns()
    pids: dict[str, int] = {}
    try:
        if warmed_up(run, WARMUP_S):
            pids = run.pids()
            t0, cpu0 = time.monotonic_ns(), {n: cpu_s(p) for n, p in pids.items()}
            t1, cpu1, ended = window(run, pids, t0, cpu0, seconds)
        else:
            t0, t1, cpu0, cpu1, ended = started, time.monotonic_ns(), {}, {}, True
    finally:
        code = run.stop()
    if not timing.exists():
        raise RuntimeError(f"{name}: no timing file (launcher exit {code}); see {log}")
    data = np.load(timing)
    stats = loop_stats(data, period_s, t0, t1)
    cycles = stats["cycles"]
    stats["cpu_us_per_cycle"] = {n: (cpu1[n] - cpu0[n]) * 1e6 / cycles for n in cpu1}
    stats["cpu_pct"] = {n: 100.0 * (cpu1[n] - cpu0[n]) / ((t1 - t0) * 1e-9) for n in cpu1}
    if ended:
        stats["ended_after_s"] = (t1 - started) * 1e-9
    return stats


def warmed_up(run: Run, seconds: float) -> bool:
    """Whether the run is still going after `seconds` (False as soon as it ended)."""
    end = time.monotonic() + seconds
    while (now := time.monotonic()) < end:
        if run.popen.poll() is not None:
            return False
        time.sleep(min(SAMPLE_S, end - now))
    return run.popen.poll() is None


def window(run: Run, pids: dict[str, int], t0: int, cpu0: dict[str, float],
           seconds: float) -> tuple[int, dict[str, float], bool]:
    """The end of the measurement window and every process's CPU then: `seconds` after t0, or the
    last reading before the run ended by itself (True)."""
    t1, cpu1, end = t0, cpu0, t0 + int(seconds * 1e9)
    while (now := time.monotonic_ns()) < end:
        time.sleep(min(SAMPLE_S, (end - now) * 1e-9))
        try:
            reading = {n: cpu_s(p) for n, p in pids.items()}
        except OSError:   # a process is gone
            return t1, cpu1, True
        t1, cpu1 = time.monotonic_ns(), reading
        if run.popen.poll() is not None:
            return t1, cpu1, True
    return t1, cpu1, False


def bench_loop(seconds: float, env: dict[str, str]) -> dict[str, Any]:
    results = {}
    configs = [("separate, default executor", {"HOP_EXECUTOR": "single"} | BEFORE, ["--separate"]),
               ("separate, EventsExecutor", {"HOP_EXECUTOR": "events"} | AFTER, ["--separate"]),
               ("composed, EventsExecutor, before", {"HOP_EXECUTOR": "events"} | BEFORE, ["--compose"]),
               ("composed, EventsExecutor", {"HOP_EXECUTOR": "events"} | AFTER, ["--compose"])]
    try:
        from rclpy.experimental import EventsExecutor  # noqa: F401
    except ImportError:
        print("bench: this rclpy has no EventsExecutor; those rows are skipped", flush=True)
        configs = configs[:1]
    for label, extra_env, extra in configs:
        tag = re.sub(r"\W+", "_", label)
        timing = OUT / f"loop_{tag}.npz"
        timing.unlink(missing_ok=True)
        sim = params_file(REPO / "config" / "sim.yaml", OUT / f"sim_{tag}.yaml", {"bench.timing_file": str(timing)})
        args = ["--realtime", "--targets", "0.5@0", "--grounds", "0@0", "--sim-params", str(sim), *extra]
        print(f"bench: loop latency, {label}, {seconds:.0f} s ...", flush=True)
        results[label] = measured_loop("sim.py", args, env | extra_env, timing, seconds, f"loop_{tag}")
    return results


def bench_driver(seconds: float, env: dict[str, str]) -> dict[str, Any]:
    results = {}
    for label, tag, layout in (("a process per node", "separate", ["--layout", "separate"]),
                               ("driver, VMC, planner composed, through DDS", "compose_topics",
                                ["--layout", "composed", "--handoff", "topics"]),
                               ("driver, VMC, planner composed, direct hand-off", "compose",
                                ["--layout", "composed", "--handoff", "direct"]),
                               ("driver and VMC composed, direct hand-off; planner apart (default)", "loop",
                                ["--layout", "loop", "--handoff", "direct"]),
                               ("the same at SCHED_FIFO 50 (--rt-priority 50)", "loop_rt",
                                ["--layout", "loop", "--handoff", "direct", "--rt-priority", "50"]),
                               # what recording costs the loop (issue 24): the bag alone, then with the CAN log
                               ("the default recording, without the CAN log (--record DIR --no-can-log)", "rec",
                                ["--record", str(OUT / "rec_bags"), "--no-can-log"]),
                               ("the default recording, with the CAN log (--record DIR)", "rec_can",
                                ["--record", str(OUT / "rec_can_bags")]),
                               # issue 26: the default layout at 1 kHz, every node's control period halved
                               (FAST_LABEL, "loop_1khz", ["--layout", "loop", "--handoff", "direct", "--robot-params",
                                                          str(params_file(REPO / "config" / "robot.yaml",
                                                                          OUT / "robot_1khz.yaml",
                                                                          {"control_period_s": FAST_PERIOD_S}))])):
        timing = OUT / f"loop_driver_{tag}.npz"
        timing.unlink(missing_ok=True)
        if "--record" in layout:   # a bag of this run only
            shutil.rmtree(layout[layout.index("--record") + 1], ignore_errors=True)
        drv = params_file(REPO / "config" / "driver.yaml", OUT / f"driver_{tag}.yaml",
                          {"bench.timing_file": str(timing)})
        print(f"bench: driver with emulated drives, {label}, {seconds:.0f} s ...", flush=True)
        results[label] = measured_loop("robot.py", ["--emulate", *layout, "--targets", "0.5@0", "--driver-params",
                                                    str(drv)], env, timing, seconds, f"loop_driver_{tag}",
                                       FAST_PERIOD_S if label == FAST_LABEL else PERIOD_S)
    return results


BEFORE = {"HOP_GC": "default", "HOP_SIM_DYNAMICS": "reference"}   # the code as it was before make bench
AFTER = {"HOP_GC": "tuned", "HOP_SIM_DYNAMICS": "scalar"}


def bench_lockstep(seconds: float, env: dict[str, str]) -> dict[str, Any]:
    """sim + VMC + planner in lockstep, nothing else on the graph, for `seconds` of wall time after
    the warm-up: simulated seconds per wall second from the sim's own record of its steps."""
    sys.path.insert(0, str(REPO / "launch"))
    import sim as sim_launcher
    results = {}
    for label, layout, extra_env in (("separate processes, before", ["--separate"], BEFORE),
                                     ("separate processes, after", ["--separate"], AFTER),
                                     ("composed, before", ["--compose", "--handoff", "topics"], BEFORE),
                                     ("composed, through DDS", ["--compose", "--handoff", "topics"], AFTER),
                                     ("composed, direct hand-off", ["--compose"], AFTER)):
        tag = re.sub(r"\W+", "_", label)
        timing = OUT / f"lockstep_{tag}.npz"
        timing.unlink(missing_ok=True)
        sim = params_file(REPO / "config" / "sim.yaml", OUT / f"sim_lockstep_{tag}.yaml",
                          {"bench.timing_file": str(timing)})
        argv = ["--lockstep", "--targets", "0.5@0", "--sim-params", str(sim), *layout]
        procs = sim_launcher.build(sim_launcher.parse(argv), scenario=False)
        print(f"bench: lockstep, {label}, {seconds:.0f} s ...", flush=True)
        log = (OUT / f"lockstep_{tag}.log").open("w")
        popens = [subprocess.Popen(p.argv, stdout=log, stderr=subprocess.STDOUT, env=env | extra_env,
                                   start_new_session=True) for p in procs]
        try:
            time.sleep(WARMUP_S)
            t0 = time.monotonic_ns()
            time.sleep(seconds)
            t1 = time.monotonic_ns()
        finally:
            stop_all(popens)
            log.close()
        if not timing.exists():
            raise RuntimeError(f"lockstep {label}: no timing file; see {log.name}")
        pub = np.load(timing)["published_ns"]
        pub = pub[(pub >= t0) & (pub <= t1)]
        results[label] = {"steps": int(pub.size), "wall_s": (t1 - t0) * 1e-9,
                          "speed": float((pub.size - 1) * PERIOD_S / ((pub[-1] - pub[0]) * 1e-9)),
                          "step_p50_ms": float(np.median(np.diff(pub)) * 1e-6)}
    return results


def bench_calibration(budget_s: float) -> dict[str, Any] | None:
    try:
        from takeoff_ivp import compare
    except ImportError as err:   # scipy is in requirements.txt; without it the baseline cannot run
        print(f"bench: calibration sweep skipped, its solve_ivp baseline cannot run: {err}", flush=True)
        return None
    print(f"bench: calibration sweep, batch against solve_ivp (budget {budget_s:.0f} s) ...", flush=True)
    return compare(budget_s)


#: the floor's runs: each reader this many times, alternated, for this long each [s]
FLOOR_ROUNDS, FLOOR_SECONDS = 2, 10.0


def bench_floor(env: dict[str, str]) -> dict[str, Any]:
    """What one message costs a publisher and a reader here, and the host's speed (bench/dds_floor.py)."""
    import dds_floor

    print("bench: what one message costs a publisher and a reader (bench/dds_floor.py) ...", flush=True)
    return dds_floor.measure_all(FLOOR_SECONDS, FLOOR_ROUNDS, env)


#: The CAN log's windows as the table names them
CANLOG_KINDS = {"off": "none", "on": "hop-can-log (as --record starts it)", "per-frame": "woken by each frame"}
#: each window of the CAN log's comparison [s]
CANLOG_WINDOW_S = 8.0


def bench_canlog(rounds: int, env: dict[str, str]) -> dict[str, Any] | None:
    """The CAN log's cost inside one robot run, the logger as --record starts it against none."""
    import can_log_cost

    return can_log_cost.measure(env, ["off", "on"], rounds, CANLOG_WINDOW_S)


def fmt(v: float, digits: int = 2) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def _label(label: str, s: dict[str, Any]) -> str:
    """A row's name, and when the run ended by itself before its window was over (a fall ends it)."""
    ended = s.get("ended_after_s")
    return label if ended is None else f"{label} (ended by itself {ended:.0f} s after its start: see its log)"


def markdown(res: dict[str, Any]) -> str:
    m = res["machine"]
    lines = [f"Machine: {m['cpus']} CPUs ({m['cpu']}), Python {m['python']}, {m['date']}.", ""]
    if "loop" in res:
        base = res["loop"].get("separate, default executor")
        lines += ["**Control loop, sim in real time at 500 Hz** (joint state published -> matching command back "
                  f"at the sim; {res['loop_seconds']:.0f} s per row after {WARMUP_S:.0f} s warm-up)", "",
                  "| configuration | cycles | p50 [ms] | p99 [ms] | max [ms] | deadline misses | p99 vs baseline | "
                  "sim period p50 / p99 / max [ms] |", "|---|---:|---:|---:|---:|---:|---:|---|"]
        for label, s in res["loop"].items():
            ratio = s["latency_p99_ms"] / base["latency_p99_ms"] if base else float("nan")
            lines.append(f"| {_label(label, s)} | {s['cycles']:.0f} | {fmt(s['latency_p50_ms'])} | "
                         f"{fmt(s['latency_p99_ms'])} | "
                         f"{fmt(s['latency_max_ms'])} | {fmt(s['deadline_miss_pct'])} % | {fmt(ratio)}× | "
                         f"{fmt(s['period_p50_ms'])} / {fmt(s['period_p99_ms'])} / {fmt(s['period_max_ms'])} |")
        lines += ["", "**CPU per cycle** [µs of CPU per 2 ms cycle, each process; % of one core]", "",
                  "| configuration | " + " | ".join(["sim", "vmc", "planner", "scenario", "loop (composed)"]) + " |",
                  "|---|---:|---:|---:|---:|---:|"]
        for label, s in res["loop"].items():
            cells = []
            for n in ("sim", "vmc", "planner", "scenario", "loop"):
                us, pct = s["cpu_us_per_cycle"].get(n), s["cpu_pct"].get(n)
                cells.append("" if us is None else f"{us:.0f} ({pct:.0f} %)")
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
    if "floor" in res:
        f = res["floor"]
        loop_s = f["python_loop_s"]
        lines += ["**What one message costs** (bench/dds_floor.py: serialized JointStates every 2 ms to a raw "
                  "EventsExecutor reader of depth 50 in another process that does nothing with them; each process's "
                  f"CPU per message, every thread; {f['seconds']:.0f} s per run, the readers alternated; a "
                  f"1e7-iteration Python loop {loop_s[0]:.2f} s before, {loop_s[1]:.2f} s after: the host's speed, "
                  "which every CPU figure here scales with)", "",
                  "| reader | publisher [µs] | reader [µs] | lost / taken |", "|---|---|---|---|"]
        for reader, runs in f["runs"].items():
            pub = ", ".join(f"{x['publisher_us']:.0f}" for x in runs)
            sub = ", ".join(f"{x['subscriber_us']:.0f}" for x in runs)
            taken = ", ".join(f"{x['lost']} / {x['taken']}" for x in runs)
            lines.append(f"| {reader.replace('_', ' ')} | {pub} | {sub} | {taken} |")
        lines.append("")
    if "driver" in res:
        lines += ["**Driver with two emulated drives** (launch/robot.py --emulate; joint state published -> command "
                  f"back at the driver; {res['driver_seconds']:.0f} s per row)", "",
                  "| configuration | cycles | rate [Hz] | p50 [ms] | p99 [ms] | max [ms] | deadline misses | "
                  "period p50 / p99 / max [ms] | CPU per cycle [µs] |", "|---|---:|---:|---:|---:|---:|---:|---|---|"]
        for label, s in res["driver"].items():
            cpu = ", ".join(f"{n} {s['cpu_us_per_cycle'][n]:.0f}" for n in s["cpu_us_per_cycle"])
            lines.append(f"| {_label(label, s)} | {s['cycles']:.0f} | {s['rate_hz']:.0f} | "
                         f"{fmt(s['latency_p50_ms'])} | {fmt(s['latency_p99_ms'])} | {fmt(s['latency_max_ms'])} | "
                         f"{fmt(s['deadline_miss_pct'])} % | "
                         f"{fmt(s['period_p50_ms'])} / {fmt(s['period_p99_ms'])} / {fmt(s['period_max_ms'])} | {cpu} |")
        lines.append("")
    if res.get("canlog"):
        c = res["canlog"]
        lines += ["**The CAN log inside one robot run** (bench/can_log_cost.py: launch/robot.py --emulate --record "
                  "--no-can-log, hop-can-log started on its bus and stopped again, a window of each kind per round, "
                  f"{c['window_s']:.0f} s each, the order rotated; {c['runs']} run(s))", "",
                  "| logger | rounds | p99 with / without, per round: median [90 % interval] | pooled p99 [ms] | "
                  "pooled ratio | logger CPU [% of a core] |", "|---|---:|---|---:|---:|---:|"]
        for kind in ("off", "on", "per-frame"):
            s = c.get(kind)
            if s is None:
                continue
            ratio = (f"{s['ratio_median']:.3f} [{s['ratio_lo']:.3f}, {s['ratio_hi']:.3f}]" if "ratio_median" in s
                     else "1 (the baseline)")
            lines.append(f"| {CANLOG_KINDS[kind]} | {s['rounds']} | {ratio} | {s['pooled_p99_ms']:.3f} | "
                         f"{s.get('pooled_ratio', 1.0):.3f} | {s['cpu_pct']:.1f} |")
        lines.append("")
    if "calibration" in res:
        c = res["calibration"]
        lines += ["**Calibration sweep** (the takeoff simulations of hop-calibrate)", "",
                  "| method | samples | wall [s] | per sample [ms] | ratio |", "|---|---:|---:|---:|---:|",
                  f"| vectorised batch, full grid | {c['batch_samples']} | {c['batch_s']:.2f} | "
                  f"{1e3 * c['batch_s'] / c['batch_samples']:.3f} | 1 |",
                  f"| solve_ivp loop, one at a time | {c['ivp_samples']} | {c['ivp_s']:.1f} | "
                  f"{1e3 * c['ivp_s'] / c['ivp_samples']:.1f} | {c['ratio']:.0f}× slower |", "",
                  f"Largest summit-height difference on the {c['ivp_samples']} common samples: "
                  f"{1e3 * c['max_diff_m']:.3f} mm (RMS {1e3 * c['rms_diff_m']:.3f} mm). {c['note']}", ""]
    if "lockstep" in res:
        lines += ["**Lockstep, sim + VMC + planner** (the nodes of launch/sim.py --lockstep [--compose], no "
                  f"scenario; {res['lockstep_seconds']:.0f} s of wall time after {WARMUP_S:.0f} s warm-up; before: "
                  "HOP_GC=default HOP_SIM_DYNAMICS=reference)", "",
                  "| configuration | steps | step p50 [ms] | sim s per wall s |", "|---|---:|---:|---:|"]
        for label, s in res["lockstep"].items():
            lines.append(f"| {label} | {s['steps']} | {s['step_p50_ms']:.3f} | {s['speed']:.2f}× |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench/run.py", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="measurement per loop configuration [s]")
    ap.add_argument("--driver-seconds", type=float, default=30.0)
    ap.add_argument("--lockstep-seconds", type=float, default=12.0, help="wall seconds per lockstep run")
    ap.add_argument("--ivp-budget-s", type=float, default=100.0, help="wall time for the solve_ivp loop [s]")
    ap.add_argument("--canlog-rounds", type=int, default=8, help="rounds of the CAN log's comparison")
    ap.add_argument("--only", default=",".join(PARTS))
    args = ap.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 60))
    env.setdefault("PYTHONUNBUFFERED", "1")
    cpu = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                if ln.startswith("model name")), platform.processor())
    res: dict[str, Any] = {"machine": {"cpus": os.cpu_count(), "cpu": cpu, "python": platform.python_version(),
                                       "date": time.strftime("%Y-%m-%d %H:%M")}}
    only = set(args.only.split(","))
    start = time.monotonic()
    if "loop" in only:
        res["loop"], res["loop_seconds"] = bench_loop(args.seconds, env), args.seconds
    if "floor" in only:
        res["floor"] = bench_floor(env)
    if "driver" in only:
        res["driver"], res["driver_seconds"] = bench_driver(args.driver_seconds, env), args.driver_seconds
    if "canlog" in only:
        res["canlog"] = bench_canlog(args.canlog_rounds, env)
    if "calibration" in only:
        calibration = bench_calibration(args.ivp_budget_s)
        if calibration is not None:
            res["calibration"] = calibration
    if "lockstep" in only:
        res["lockstep"], res["lockstep_seconds"] = bench_lockstep(args.lockstep_seconds, env), args.lockstep_seconds
    res["total_s"] = time.monotonic() - start
    (OUT / "results.json").write_text(json.dumps(res, indent=1, default=float))
    text = markdown(res)
    (OUT / "results.md").write_text(text + f"\nWhole bench: {res['total_s']:.0f} s.\n")
    if only >= set(PARTS):   # the whole bench: the committed tables
        command = " ".join(["bench/run.py", *(sys.argv[1:] if argv is None else argv)])
        DOC.write_text(f"# Benchmark results (generated)\n\nWritten by `make bench` (`{command}`); do not edit by "
                       f"hand. What each table measures and why: [benchmarks.md](benchmarks.md).\n\n{text}\n"
                       f"Whole bench: {res['total_s']:.0f} s.\n")
    print("\n" + text)
    print(f"bench: {res['total_s']:.0f} s in all; results in {OUT / 'results.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
