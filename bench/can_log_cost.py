#!/usr/bin/env python3
"""What the CAN log costs the loop (issue 24): one launch/robot.py --emulate --record --no-can-log run,
in which this tool starts hop-can-log on the emulated bus (as the launcher does without
--no-can-log; and waking to each frame, --batch-s 0) and stops it again, a window of each kind per
round, the order rotated. The loop's sample-to-command p99 of each window from the driver's timing
file, as make bench reads it: each logger's per-round p99 ratio to the round's window without one,
the median and a bootstrap 90 % interval of it, and the p99 of each kind's windows pooled. Within
one run the windows share the machine's state, which between runs moved a p99 by +-30 %.

    .venv/bin/python bench/can_log_cost.py [--rounds 12] [--window-s 10]
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy as np  # noqa: E402

from hop_driver.canlog import READY_LINE  # noqa: E402
from hop_vmc.loop_timing import loop_stats  # noqa: E402

from run import OUT, PERIOD_S, REPO, WARMUP_S, Run, cpu_s, params_file, warmed_up  # noqa: E402

#: after the logger started (its first line) or ended, before a window opens: its start-up is not the cost
SETTLE_S = 1.0
READY_TIMEOUT_S = 30.0


#: The kinds of window: no logger, hop-can-log as launch/robot.py starts it, and the same waking to
#: each frame (--batch-s 0, as it was before it read its queue every 10 ms)
KINDS = {"off": None, "on": [], "per-frame": ["--batch-s", "0"]}


def start_logger(sock: str, out: Path, log: Path, extra: list[str]) -> subprocess.Popen:
    """hop-can-log on the hop_unix bus, once it reads it (its READY line)."""
    exe = Path(sys.executable).parent / "hop-can-log"
    proc = subprocess.Popen([str(exe), "--interface", "hop_unix", "--channel", sock, "--out", str(out), *extra],
                            stdout=subprocess.PIPE, stderr=log.open("a"), text=True)
    ready = READY_LINE.split("{")[0]
    end = time.monotonic() + READY_TIMEOUT_S
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if line.startswith(ready):
            return proc
        if not line and proc.poll() is not None:
            break
    stop_logger(proc)
    raise RuntimeError(f"hop-can-log did not start on {sock}; see {log}")


def stop_logger(proc: subprocess.Popen) -> str:
    """SIGINT, as the launcher stops it; its last line (the frame count)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        rest, _ = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        rest, _ = proc.communicate()
    lines = [s for s in (rest or "").splitlines() if s.strip()]
    return lines[-1] if lines else ""


def order(rounds: int, kinds: list[str]) -> list[str]:
    """The windows' kinds, a round of each kind at a time, the order rotated from round to round."""
    return [kinds[(r + k) % len(kinds)] for r in range(rounds) for k in range(len(kinds))]


def windows(run: Run, sock: str, kinds: list[str], rounds: int, window_s: float) -> list["Span"]:
    """Each window (Span), in order, up to the last before the run ended if it ended by itself."""
    out: list[Span] = []
    for i, kind in enumerate(order(rounds, kinds)):
        extra = KINDS[kind]
        proc = (start_logger(sock, OUT / f"canlog_cost_{i}.log", OUT / "canlog_cost_logger.txt", extra)
                if extra is not None else None)
        try:
            time.sleep(SETTLE_S)
            t0, c0 = time.monotonic_ns(), cpu_s(proc.pid) if proc else 0.0
            time.sleep(window_s)
            t1, c1 = time.monotonic_ns(), cpu_s(proc.pid) if proc else 0.0
        finally:
            last = stop_logger(proc) if proc else ""
        if run.popen.poll() is not None:   # a fault or a fall: the windows before it are measured
            print(f"window {i}: the robot run ended in it (see {run.log}); measured up to the one before", flush=True)
            break
        out.append((kind, t0, t1, (c1 - c0) / ((t1 - t0) * 1e-9)))
        print(f"window {i}: {kind} {last}", flush=True)
        time.sleep(SETTLE_S if proc else 0.0)
    return out


def measure(env: dict[str, str], kinds: list[str], rounds: int, window_s: float) -> dict[str, Any] | None:
    """Up to `rounds` rounds of windows over one robot run or more (a run that faults is followed
    by another, at most MAX_RESTARTS); report()'s figures, None without a complete round."""
    OUT.mkdir(parents=True, exist_ok=True)
    runs: list[tuple[list[Span], Any]] = []
    done = 0
    for attempt in range(MAX_RESTARTS + 1):
        spans, data = robot_run(env, kinds, rounds - done, window_s, attempt)
        runs.append((spans, data))
        done += len(spans) // len(kinds)
        if done >= rounds:
            break
    if not done:
        print("no complete round: nothing to compare", flush=True)
        return None
    return report(runs, kinds) | {"runs": len(runs), "window_s": window_s}


def main() -> int:
    ap = argparse.ArgumentParser(prog="bench/can_log_cost.py", description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=12, help="windows of each kind")
    ap.add_argument("--window-s", type=float, default=10.0)
    ap.add_argument("--kinds", default=",".join(KINDS), help=f"of {', '.join(KINDS)}; off first (the baseline)")
    args = ap.parse_args()
    kinds = args.kinds.split(",")
    if kinds[0] != "off" or not set(kinds) <= set(KINDS):
        ap.error(f"--kinds: off first, then any of {', '.join(KINDS)}")
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE=os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"))
    return 0 if measure(env, kinds, args.rounds, args.window_s) is not None else 1


#: a window: (kind, start ns, end ns, the logger's CPU share of one core)
Span = tuple[str, int, int, float]
#: runs started after one that ended by itself (a fault, a fall), at most
MAX_RESTARTS = 4


def robot_run(env: dict[str, str], kinds: list[str], rounds: int, window_s: float,
              attempt: int) -> tuple[list[Span], Any]:
    """One robot run with up to `rounds` rounds of windows: the windows measured and the driver's timing."""
    timing = OUT / f"canlog_cost_{attempt}.npz"
    timing.unlink(missing_ok=True)
    bags = OUT / f"canlog_cost_bags_{attempt}"
    shutil.rmtree(bags, ignore_errors=True)
    drv = params_file(REPO / "config" / "driver.yaml", OUT / "driver_canlog_cost.yaml",
                      {"bench.timing_file": str(timing)})
    run = Run("robot.py", ["--emulate", "--targets", "0.5@0", "--driver-params", str(drv), "--record", str(bags),
                           "--no-can-log"], env, OUT / f"canlog_cost_{attempt}.log")
    sock = str(Path(tempfile.gettempdir()) / f"hop-can-{run.popen.pid}.sock")   # launch/robot.py's bus
    spans: list[Span] = []
    try:
        if warmed_up(run, WARMUP_S):
            spans = windows(run, sock, kinds, rounds, window_s)
        else:
            print(f"run {attempt}: ended in its warm-up (see {run.log})", flush=True)
    finally:
        run.stop()
    return spans, (np.load(timing) if spans else None)


def report(runs: list[tuple[list[Span], Any]], kinds: list[str]) -> dict[str, Any]:
    """Each window's p99, each logger kind's per-round ratio to the round's window without one
    (median, bootstrap interval), and the pooled p99 of each kind: printed, and per kind returned
    (rounds, pooled_p99_ms, cpu_pct; the loggers' ratio_median, ratio_lo, ratio_hi, pooled_ratio)."""
    n = len(kinds)
    rounds: list[dict[str, float]] = []
    latency: dict[str, list] = {k: [] for k in kinds}
    cpu: dict[str, list[float]] = {k: [] for k in kinds}
    for spans, data in runs:
        if data is None:
            continue
        p99 = [loop_stats(data, PERIOD_S, t0, t1)["latency_p99_ms"] for _, t0, t1, _ in spans]
        for (kind, _, _, share), p in zip(spans, p99):
            print(f"  {kind:9s}: p99 {p:.3f} ms" + (f", the logger {100 * share:.1f} % of a core" if share else ""))
        rounds += [dict((spans[i + k][0], p99[i + k]) for k in range(n)) for i in range(0, len(spans) - n + 1, n)]
        pub, ans = np.asarray(data["published_ns"]), np.asarray(data["answered_ns"])
        for kind, t0, t1, share in spans:
            got = (pub >= t0) & (pub <= t1) & (ans >= 0)
            latency[kind].append((ans[got] - pub[got]) * 1e-6)
            cpu[kind].append(share)
    pooled = {k: float(np.percentile(np.concatenate(latency[k]), 99)) for k in kinds}
    out: dict[str, Any] = {}
    for kind in kinds:
        print(f"{kind}: pooled p99 {pooled[kind]:.3f} ms, the logger {100 * np.mean(cpu[kind]):.1f} % of a core")
        out[kind] = {"rounds": len(rounds), "pooled_p99_ms": pooled[kind], "cpu_pct": 100 * float(np.mean(cpu[kind]))}
    for kind in kinds[1:]:
        med, lo, hi = summarize(kind, [r[kind] / r["off"] for r in rounds])
        out[kind] |= {"ratio_median": med, "ratio_lo": lo, "ratio_hi": hi,
                      "pooled_ratio": pooled[kind] / pooled["off"]}
        print(f"  pooled ratio {pooled[kind] / pooled['off']:.3f}", flush=True)
    return out


def summarize(kind: str, ratios: list[float], draws: int = 10000, seed: int = 1) -> tuple[float, float, float]:
    """(median, 5 %, 95 %) of the median of the rounds' p99 ratios (bootstrap), printed."""
    if not ratios:
        print("no complete pair", flush=True)
        return math.nan, math.nan, math.nan
    r = np.asarray(ratios)
    medians = np.median(np.random.default_rng(seed).choice(r, (draws, r.size)), axis=1)
    lo, hi = np.percentile(medians, [5.0, 95.0])
    print(f"p99 {kind} / off over {r.size} rounds: {np.round(r, 2).tolist()}; median "
          f"{np.median(r):.3f}, 90 % interval of the median [{lo:.3f}, {hi:.3f}]", flush=True)
    return float(np.median(r)), float(lo), float(hi)


if __name__ == "__main__":
    sys.exit(main())
