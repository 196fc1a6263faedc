#!/usr/bin/env python3
"""CPU of the emulated drives' process (hop-emulated-drives on a hop_unix bus) per 2 ms cycle,
driven by a plain master (hop_driver.master.ElmoMaster, no ROS, no VMC) that sends small currents
every period: with the leg's physics behind the drives (config/sim.yaml, as launch/robot.py
--emulate runs them) and, as the baseline in the same run, without it. Rows alternate.

    .venv/bin/python bench/drives_cycle.py [--cycles 5000] [--rounds 2] [--exe PATH]

--exe: another hop-emulated-drives (another checkout's .venv/bin) against this master.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "launch"))
from hop_driver.master import DriverConfig, ElmoMaster, enable_controlwords  # noqa: E402
from hop_vmc.config import config_path, load_parameters  # noqa: E402

from launcher import cpu_s  # noqa: E402

WARMUP_CYCLES = 1000   # 2 s: configured, enabled, the leg let go (soft start + release margin)
CURRENT_A = 0.5


def measure(exe: str, physics: bool, cycles: int) -> float:
    """µs of CPU of the drives' process per cycle over `cycles` cycles after the warm-up."""
    sock = f"/tmp/hop-bench-drives-{os.getpid()}.sock"
    params = f"{config_path('robot.yaml')},{config_path('driver.yaml')}"
    command = [exe, "--socket", sock, "--params", params]
    command += ["--physics", str(config_path("sim.yaml"))] if physics else []
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        config = replace(DriverConfig.from_parameters(load_parameters(params, "hop_driver")),
                         interface="hop_unix", channel=sock)
        master = ElmoMaster(config)
        master.open()
        try:
            master.configure()
            master.cycle([0.0, 0.0], [0, 0])
            reading = master.reading()
            period = config.cycle_period_s
            next_t = time.perf_counter()
            cpu0 = 0.0
            for k in range(WARMUP_CYCLES + cycles):
                if k == WARMUP_CYCLES:
                    cpu0 = cpu_s(proc.pid)
                next_t += period
                master.cycle([CURRENT_A, -CURRENT_A], enable_controlwords(reading.states))
                reading = master.reading()
                delay = next_t - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            return (cpu_s(proc.pid) - cpu0) / cycles * 1e6
        finally:
            master.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def main() -> int:
    ap = argparse.ArgumentParser(prog="bench/drives_cycle.py", description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=5000)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--exe", default=shutil.which("hop-emulated-drives") or
                    os.path.join(os.path.dirname(sys.executable), "hop-emulated-drives"))
    args = ap.parse_args()
    rows: dict[bool, list[float]] = {True: [], False: []}
    for _ in range(args.rounds):
        for physics in (False, True):
            rows[physics].append(measure(args.exe, physics, args.cycles))
    print(f"| {args.exe} | µs of CPU per 2 ms cycle, each round |")
    print("|---|---|")
    for physics, label in ((False, "drives alone (baseline)"), (True, "drives with the leg")):
        print(f"| {label} | {', '.join(f'{v:.0f}' for v in rows[physics])} |")
    ratio = sum(rows[True]) / sum(rows[False])
    print(f"with the leg / alone: {ratio:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
