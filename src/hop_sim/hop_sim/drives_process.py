"""hop-emulated-drives: the two emulated drives in a process of their own, on a `hop_unix` bus.

    hop-emulated-drives --socket /tmp/hop-can.sock [--params config/driver.yaml]
                        [--emulator-params config/emulated_drives.yaml] [--physics config/sim.yaml]
                        [--rt-priority N] [--sync-paced]

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import argparse
import math
import re
import signal
import sys
import threading
import time
from dataclasses import replace
from typing import Sequence

from hop_driver.master import DriverConfig
from hop_driver.unixbus import Hub
from hop_sim.emulated_bus import EMULATOR_FILE, drive_motors, emulator_defaults
from hop_sim.emulator import EmulatedDrive, emulated_drives, tick_at_deadlines
from hop_sim.leg_load import LegLoad
from hop_vmc.config import config_path, load_parameters
from hop_vmc.realtime import real_time

TICK_S = 0.001   # the hub's first wait for frames, before the drives' clock has ticked [s]
#: ... and at its coarsest: it ticks when its next event is due (a set point's deadline, the leg
#: moving on without SYNCs, a heartbeat missing or due, a fault reaction ending) and at least this
#: often. Ticking every 1 ms instead cost the drives' process more CPU (bench/drives_cycle.py,
#: docs/benchmarks.md)
MAX_TICK_S = 0.005
#: A due event already past is taken at once; the wait until it never goes below this [s]
MIN_TICK_S = 0.0002
RELEASE_MARGIN_S = 0.5   # the leg is let go this long after the driver's soft start is over
#: No SYNC for this many periods: the leg moves on by the wall clock (the set points held)
LEG_HOLD_PERIODS = 2.0
#: A SYNC that waited longer than this for this process is printed (LATE_LINE): real drives take
#: it as it arrives, so the leg's set points meanwhile were held by the stand-in, not by the master
LATE_SYNC_S = 0.005
LATE_LINE = ("hop-emulated-drives: late: a SYNC taken {lag_ms:.1f} ms after it was on the bus "
             "(drives' clock {clock_s:.3f} s)")
#: At the end: every frame the bus carried (the master's and the drives'), for a CAN log to be counted against
FRAMES_LINE = ("hop-emulated-drives: {count} frames on the bus (a reader's socket full {queued} times, "
               "{dropped} frames lost)")
#: Each landing of the leg, as printed (the drives' clock is the bus's, as the joint states' stamps)
LANDING_LINE = ("hop-emulated-drives: hop {n}: true rise {rise_m:.4f} m, landed at {t_s:.3f} s "
                "(drives' clock {clock_s:.3f} s)")
_LANDING = re.compile(r"true rise ([-\d.]+) m, landed at [-\d.]+ s \(drives' clock ([\d.]+) s\)")


def landings_from_log(text: str) -> list[tuple[float, float]]:
    """(the drives' clock at each landing [s], its true rise [m]) from this process's output: the
    landings that hop_height.report.hop_rows matches to the planner's reports."""
    return [(float(clock), float(rise)) for rise, clock in _LANDING.findall(text)]


_LATE = re.compile(r"late: a SYNC taken ([\d.]+) ms after it was on the bus \(drives' clock ([\d.]+) s\)")


def late_syncs_from_log(text: str) -> list[tuple[float, float]]:
    """(the drives' clock [s], how late [s]) of each SYNC this process took late (LATE_LINE): the
    stand-in's own lateness, which hardware drives do not have."""
    return [(float(clock), float(lag) * 1e-3) for lag, clock in _LATE.findall(text)]


#: An emulated drive's RPDO deadline (0x1400:5) taking the current to zero, as emulator.py prints it
_CUT = re.compile(r"no set point for [\d.]+ ms: EMCY 0x8250, zero current \(was ([-\d.]+) A\)")


def cut_landings_from_log(text: str, min_current_a: float) -> list[float]:
    """The drives' clock at each landing [s] whose hop the drives' own stop spoiled: a set-point
    deadline took a current of at least min_current_a to zero since the landing before (a stance
    or a takeoff without its thrust: the master stalled past the deadline, as it must then)."""
    out, pending = [], False
    for m in re.finditer(f"{_CUT.pattern}|{_LANDING.pattern}", text):
        if m.group(1) is not None:
            pending = pending or abs(float(m.group(1))) >= min_current_a
        elif pending:
            out.append(float(m.group(3)))
            pending = False
    return out


class DrivesClock:
    """The drives' own clock, on the hub's thread after every frame that had arrived was handed on
    (`tick`): their supervision, the leg moved on by the wall clock when no SYNC comes, and what
    they report printed, a line each. It ticks when its next event is due (_next_due_bus_s and
    EmulatedDrive.clock_due_s) and at least every MAX_TICK_S, not at every frame."""

    def __init__(self, drives: list[EmulatedDrive], leg: LegLoad | None, clock: str, hold_s: float) -> None:
        self.drives, self.leg, self.clock, self.hold_s = drives, leg, clock, hold_s
        self._states = [d.state for d in drives]
        self._reported = [0, 0]   # hops and falls printed
        self._next_tick_s = -math.inf   # monotonic

    def tick(self) -> float:
        """Tick if due; the seconds until the next tick is due (the hub's wait for frames)."""
        now = time.monotonic()
        if now < self._next_tick_s:
            return self._next_tick_s - now
        bus_now = time.time()
        self._tick(now, bus_now)
        wait_s = min(MAX_TICK_S, self._next_due_bus_s() - bus_now, min(d.clock_due_s() for d in self.drives) - now)
        wait_s = max(MIN_TICK_S, wait_s)
        self._next_tick_s = now + wait_s
        return wait_s

    def _next_due_bus_s(self) -> float:
        """The bus time of the drives' next event on the bus's clock: a set point's deadline
        (0x1400:5), or with the leg on that clock the end of its hold (no SYNC for hold_s: it moves
        on by the wall clock). Their own clock's events: EmulatedDrive.clock_due_s."""
        due = min(d.rpdo_deadline_s() for d in self.drives)
        if self.leg is not None and self.clock == "bus":
            due = min(due, max(d.drive_time_s for d in self.drives) + self.hold_s)
        return due

    def _tick(self, now: float, bus_now: float) -> None:
        drives, leg = self.drives, self.leg
        if leg is not None and self.clock == "bus" and bus_now - max(d.drive_time_s for d in drives) > self.hold_s:
            # no SYNC: the leg does not wait for one. A set point's deadline (a timer in the drive's
            # hardware) that ran out meanwhile zeroes the current at its time, not when we got here
            tick_at_deadlines(drives, now, bus_now, leg.advance_to)
            leg.advance_to(bus_now)
        lag_s = max(d.max_sync_lag_s for d in drives)
        if lag_s > LATE_SYNC_S:   # the stand-in itself was late: what the leg did meanwhile is not the robot's
            print(LATE_LINE.format(lag_ms=lag_s * 1000.0, clock_s=bus_now), flush=True)
        for i, d in enumerate(drives):
            d.max_sync_lag_s = 0.0
            d.tick(now, bus_now if self.clock == "bus" else float("nan"))
            while d.events:
                print(f"hop-emulated-drives: {d.events.pop(0)}", flush=True)
            if d.state is not self._states[i]:
                self._states[i] = d.state
                print(f"hop-emulated-drives: drive {d.node_id}: {d.state.value}", flush=True)
        if leg is not None:
            self._report_leg(leg)

    def _report_leg(self, leg: LegLoad) -> None:
        for t_s, rise_m, clock_s in leg.rises[self._reported[0]:]:
            self._reported[0] += 1
            print(LANDING_LINE.format(n=self._reported[0], rise_m=rise_m, t_s=t_s, clock_s=clock_s), flush=True)
        if leg.falls > self._reported[1]:
            self._reported[1] = leg.falls
            print(f"hop-emulated-drives: fall: hip {leg.hip_m():.3f} m above the ground", flush=True)


def _arguments(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="hop-emulated-drives", description=__doc__.splitlines()[0])
    ap.add_argument("--socket", required=True, help="path of the hop_unix bus socket (created here)")
    ap.add_argument("--params", default=f"{config_path('robot.yaml')},{config_path('driver.yaml')}",
                    help="robot.yaml,driver.yaml: the robot's actuator, then its drives (node IDs, encoders, polarity, "
                         "zero offsets); the later file wins")
    ap.add_argument("--emulator-params", default=str(config_path(EMULATOR_FILE)),
                    help="emulated_drives.yaml: the joint behind each drive without --physics")
    ap.add_argument("--physics", default="", help="sim.yaml: the leg's dynamics behind the drives")
    ap.add_argument("--sync-paced", action="store_true",
                    help="the drives' time is one period per SYNC (the leg waits for the master); default: the wall "
                         "clock")
    ap.add_argument("--rt-priority", type=int, default=0, metavar="N",
                    help="SCHED_FIFO priority N (1-99) for this process; 0: normal scheduling, the default")
    return ap.parse_args(sys.argv[1:] if argv is None else argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = _arguments(argv)
    if args.rt_priority:
        real_time(args.rt_priority, "hop-emulated-drives")
    config = DriverConfig.from_parameters(load_parameters(args.params, "hop_driver"))
    motors = drive_motors(config, emulator_defaults(args.emulator_params))
    leg = None
    if args.physics:
        # the operator lets go of the leg once the driver's soft start is over (the current limit
        # ramps up over safety.soft_start_s after enabling), and a little later
        values = load_parameters(args.params, "hop_driver")
        leg = LegLoad(args.physics, config.polarity, float(values["safety.soft_start_s"]) + RELEASE_MARGIN_S)
        motors = [replace(m, initial_position_rad=q) for m, q in zip(motors, leg.initial_q_rad)]
    hub = Hub(args.socket)
    clock = "sync" if args.sync_paced else "bus"
    drives = emulated_drives(config.node_ids, motors, send=hub.send, load=leg, clock=clock)
    hub.listeners = [d.on_message_received for d in drives]
    hub.idle_s, hub.on_idle = TICK_S, DrivesClock(drives, leg, clock, LEG_HOLD_PERIODS * config.cycle_period_s).tick
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"hop-emulated-drives: drives {list(config.node_ids)} on hop_unix {args.socket}", flush=True)
    try:
        stop.wait()
    finally:
        hub.close()
    print(FRAMES_LINE.format(count=hub.frames, queued=hub.queued, dropped=hub.dropped), flush=True)
    print("hop-emulated-drives: stopped", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
