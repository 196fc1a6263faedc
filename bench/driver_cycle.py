#!/usr/bin/env python3
"""CPU cost of the driver's 2 ms cycle with two emulated drives (no ROS), measured in one run:
the master's own thread (pack and send RPDOs and SYNC, read the TPDO values) and the whole
process (master, python-can's bus threads and both emulated drives).

    .venv/bin/python bench/driver_cycle.py [--cycles 5000]
"""

import argparse
import sys
import time

from hop_driver.master import DriverConfig, ElmoMaster, enable_controlwords
from hop_sim.emulated_bus import InProcessDrives


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cycles", type=int, default=5000)
    args = ap.parse_args()
    sys.setswitchinterval(0.0005)  # as the driver node does
    master = ElmoMaster(DriverConfig(interface="virtual", channel="bench"), InProcessDrives())
    master.open()
    master.configure()
    master.cycle([0.0, 0.0], [0, 0])
    reading = master.reading()
    period = master.config.cycle_period_s
    thread_cpu = 0.0
    proc0, wall0 = time.process_time(), time.perf_counter()
    late = 0
    next_t = time.perf_counter()
    for _ in range(args.cycles):
        next_t += period
        t0 = time.thread_time()
        master.cycle([1.0, -1.0], enable_controlwords(reading.states))
        reading = master.reading()
        thread_cpu += time.thread_time() - t0
        delay = next_t - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        else:
            late += 1
    wall = time.perf_counter() - wall0
    proc = time.process_time() - proc0
    stale = max(master.tpdo_age_cycles())
    master.close()
    n = args.cycles
    print(f"cycles {n}, rate {n / wall:.0f} Hz (target {1 / period:.0f}), overran {100 * late / n:.1f} %")
    print(f"master thread CPU per cycle: {thread_cpu / n * 1e6:.0f} us")
    print(f"whole process CPU per cycle (master + bus threads + 2 emulated drives): {proc / n * 1e6:.0f} us")
    print(f"TPDO age at the end: {stale} cycles")
    return 0


if __name__ == "__main__":
    sys.exit(main())
