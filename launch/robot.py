#!/usr/bin/env python3
"""The robot: CAN driver, VMC and planner nodes, in real time.

    launch/robot.py [--emulate [--sim-params FILE]] [--layout loop|composed|separate] [--handoff direct|topics]
                    [--rt-priority N] [--duration S] [--targets 0.5@0,...] [--driver-params FILE]
                    [--robot-params FILE] [--report FILE] [--record DIR [--analyze [--animate]]]
                    [--stall loop|planner|both [--stall-ms 10-40] [--stall-every-s 1-3] [--stall-seed N]]

--emulate runs the driver against two emulated drives in a process of their own
(hop-emulated-drives, on a hop_unix bus over a Unix-domain socket), as real drives are: they keep
their own clock and stop by themselves when the driver's heartbeat stops. Behind them is the leg
(the simulator's rigid-body dynamics with the plant of --sim-params), turned by the drives'
currents and read through their encoders: the robot stack hops through the real CAN path (driver,
PDOs, VMC, planner) without the robot; the drives' process prints each hop's true rise. The leg
moves on the wall clock (the drives sample at their SYNC's time on the bus; a late master is late
for the leg too); --sync-paced counts one period per SYNC instead. Without it the driver uses
config/driver.yaml as it is: socketcan can0, the robot's drives. The driver configures and activates itself at
start (autostart); Ctrl-C stops everything and leaves the drives disabled. --rt-priority N runs
the loop's process at SCHED_FIFO N, the planner's at N - 1 (its phase changes switch the VMC's
gains), and with --emulate the emulated drives' at N (they stand for hardware with its own real
time). --record DIR also logs every frame on the driver's bus beside the bag
(DIR/hop_<time>_can.log, hop-can-log). --stall stops the loop's process, the planner's or both for 10-40 ms every 1-3 s
(launch/stall.py, SIGSTOP/SIGCONT by PID, seeded), as a machine that takes the CPU from them does.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from launcher import REPO, Proc, add_record_arguments, composed, executable, launch_main, params_files  # noqa: E402

CONFIG = REPO / "config"
LAYOUTS = ("loop", "composed", "separate")


#: The emulated drives' SCHED_FIFO priority (--drives-rt-priority): above the loop's (--rt-priority 50)
DRIVES_RT_PRIORITY = 80


def parse(argv: list[str]) -> argparse.Namespace:
    from hop_sim.composed import add_loop_arguments

    ap = argparse.ArgumentParser(prog="launch/robot.py", description=__doc__.splitlines()[0])
    ap.add_argument("--emulate", action="store_true", help="emulated drives and the leg in their own process (hop_unix "
                                                           "bus)")
    ap.add_argument("--sim-params", default=str(CONFIG / "sim.yaml"), help="the emulated leg's plant (with --emulate)")
    ap.add_argument("--sync-paced", action="store_true",
                    help="with --emulate: the leg's time is one period per SYNC (it waits for the master); default: "
                         "the wall clock, as a real leg")
    ap.add_argument("--duration", type=float, default=0.0, help="seconds to run; 0: until Ctrl-C")
    ap.add_argument("--targets", default="", help="target summit heights, value@seconds,... [m]")
    ap.add_argument("--report", default="", help="write the per-hop report as JSON here")
    ap.add_argument("--driver-params", default=str(CONFIG / "driver.yaml"))
    ap.add_argument("--robot-params", default=str(CONFIG / "robot.yaml"),
                    help="the controller (default config/robot.yaml); base.yaml,overlay.yaml,...: later files win")
    layout = ap.add_mutually_exclusive_group()
    layout.add_argument("--layout", choices=LAYOUTS, default="loop",
                        help="loop (default): driver and VMC in one process (hop-composed --no-planner), the "
                             "planner in its own; composed: all three in one; separate: a process each")
    layout.add_argument("--compose", dest="layout", action="store_const", const="composed",
                        help="the same as --layout composed")
    layout.add_argument("--separate", dest="layout", action="store_const", const="separate",
                        help="the same as --layout separate")
    add_loop_arguments(ap)   # --handoff, --rt-priority: for the loop and composed layouts
    ap.add_argument("--drives-rt-priority", type=int, default=DRIVES_RT_PRIORITY, metavar="N",
                    help="--emulate: the emulated drives' process at SCHED_FIFO N, whatever --rt-priority says: "
                         f"they stand for hardware with its own real time (default {DRIVES_RT_PRIORITY}, above the "
                         "loop's; normal scheduling with a warning where not allowed); 0: normal scheduling")
    ap.add_argument("--domain-id", type=int, default=None)
    ap.add_argument("--timeout", type=float, default=None, help="stop everything after this many wall seconds")
    add_record_arguments(ap)
    ap.add_argument("--no-can-log", action="store_true", help="with --record: no CAN log beside the bag")
    ap.add_argument("--stall", choices=("loop", "planner", "both"), default="",
                    help="stop that process (the loop's: driver and VMC; the planner's) for a while, again and again "
                         "(launch/stall.py)")
    ap.add_argument("--stall-ms", default="10-40", help="--stall: the length of each stall [ms], low-high")
    ap.add_argument("--stall-every-s", default="1-3", help="--stall: the pause between stalls [s], low-high")
    ap.add_argument("--stall-seed", type=int, default=1)
    ap.add_argument("--stall-log", default="", help="--stall: write each stall's start and length here")
    return ap.parse_args(argv)


#: What a robot run records: everything the robot measured and decided, not the views derived from
#: it by kinematics (/hop/leg_state) or for RViz (/hop/leg_markers), which cost the recorder, the VMC
#: and the planner their making and taking at 500 Hz (measured: --record took 75 % of a core here and
#: four runs of five faulted while it started; hop-analyze draws the leg from /joint_states).
ROBOT_TOPICS = ("/joint_states", "/hop/current_cmd", "/hop/vmc_target", "/hop/phase", "/hop/hop_report",
                "/hop/summit_height", "/hop/target_height", "/hop/contact_force", "/diagnostics")


def build(args: argparse.Namespace, recorder: Proc | None = None) -> list[Proc]:
    from hop_sim.schedule import format_schedule, parse_schedule

    if recorder is not None:   # the EventsExecutor: less than half the CPU, missed messages not counted
        recorder.argv += ["--topics", ",".join(ROBOT_TOPICS), "--executor", "events"]

    targets = parse_schedule(args.targets)
    # the driver configures once the other processes' readers of /joint_states have matched it
    # (autostart_subscribers): a reader matching the 500 Hz stream held the loop ~335 ms
    readers = {"loop": 1 + (args.handoff == "topics"), "separate": 2, "composed": 0}[args.layout]
    if recorder is not None and readers:   # composed: the planner reads in the loop's own process
        readers += 1
    # the robot's files first (joints, control period, actuator), then the driver's
    driver = ["--ros-args", *params_files(f"{args.robot_params},{args.driver_params}"), "-p", "autostart:=true",
              "-p", f"autostart_subscribers:={readers}"]
    drives = []
    if args.emulate:
        sock = str(Path(tempfile.gettempdir()) / f"hop-can-{os.getpid()}.sock")
        driver += ["-p", "can.interface:=hop_unix", "-p", f"can.channel:={sock}"]
        # stopped after the driver, so that its last frames (zero, disable) reach them
        # the emulated drives stand for hardware with its own real time: SCHED_FIFO by default. At
        # normal priority this process took SYNCs 5-71 ms late (5-43 times in 40 s runs, one throw and
        # fall at a 71 ms one) and so held the leg's set points itself, which real drives never do
        drives_rt = args.drives_rt_priority
        rt = ["--rt-priority", str(drives_rt)] if drives_rt else []
        rt += ["--sync-paced"] if args.sync_paced else []
        drives = [Proc("drives", executable("hop_sim", "hop-emulated-drives")
                       + ["--socket", sock, "--params", f"{args.robot_params},{args.driver_params}",
                          "--physics", args.sim_params] + rt,
                       stop_last=True, realtime=bool(drives_rt))]
    if recorder is not None and not args.no_can_log:   # every frame on the bus beside the bag, from a reader of its own
        drives += [can_logger(args, recorder, sock if args.emulate else None)]
    common = ["--ros-args", *params_files(args.robot_params)]
    planner = list(common)
    # its phase changes switch the VMC's gains: below the loop's priority, but not starved behind
    # the loop and the drives (with normal scheduling it switched the flight gains up to 30 ms late)
    planner_rt = ["--rt-priority", str(max(1, args.rt_priority - 1))] if args.rt_priority else []
    initial = [v for t, v in targets if t == 0.0]
    if initial:
        planner += ["-p", f"planner.initial_target_m:={initial[-1]}"]
    scenario = ["--targets", format_schedule(targets), "--duration", str(args.duration)]
    if args.report:
        scenario += ["--out", args.report]
    scenario_proc = Proc("scenario", executable("hop_sim", "hop-scenario") + scenario, main=True)
    if args.layout in ("loop", "composed"):
        command = executable("hop_sim", "hop-composed") + ["--driver-params", args.driver_params,
                                                         "--robot-params", args.robot_params,
                                                         "--handoff", args.handoff]
        if args.rt_priority:
            command += ["--rt-priority", str(args.rt_priority)]
        # the loop's process last, once the others have done their start-up work (Proc.after_quiet)
        if args.layout == "loop":   # the planner out of the loop's process: it is not in the 2 ms path
            loop = composed(command + ["--no-planner"], [("driver", driver), ("vmc", common)])
            loop.after_quiet, loop.realtime = True, bool(args.rt_priority)
            return drives + [Proc("planner", executable("hop_height", "planner_node") + planner_rt + planner,
                                  realtime=bool(args.rt_priority)), scenario_proc, loop]
        loop = composed(command, [("driver", driver), ("vmc", common), ("planner", planner)])
        loop.after_quiet, loop.realtime = True, bool(args.rt_priority)
        return drives + [scenario_proc, loop]
    return drives + [
        Proc("vmc", executable("hop_vmc", "vmc_node") + common),
        Proc("planner", executable("hop_height", "planner_node") + planner),
        scenario_proc,
        Proc("driver", executable("hop_driver", "driver_node") + driver, after_quiet=True),
    ]


def can_logger(args: argparse.Namespace, recorder: Proc, hop_unix_socket: str | None) -> Proc:
    """hop-can-log on the driver's bus (the emulated drives' hop_unix socket, or driver.yaml's
    interface and channel), writing BAG_can.log beside the recorder's bag (candump format)."""
    from hop_vmc.config import load_parameters

    bag = Path(recorder.argv[recorder.argv.index("--out") + 1])
    if hop_unix_socket is not None:
        bus = ["--interface", "hop_unix", "--channel", hop_unix_socket]
    else:
        values = load_parameters(args.driver_params, "hop_driver")
        bus = ["--interface", str(values["can.interface"]), "--channel", str(values["can.channel"])]
    return Proc("canlog", executable("hop_driver", "hop-can-log") + bus + ["--out", f"{bag}_can.log"],
                stop_last=True)


def with_stalls(args: argparse.Namespace, procs: list[Proc]) -> list[Proc]:
    """launch/stall.py aimed at the processes --stall names (after them: it needs their PIDs)."""
    if not args.stall:
        return procs
    if args.layout != "loop":   # the layout with both a loop's and a planner's process
        raise ValueError(f"--stall {args.stall} needs the default layout (loop), got {args.layout}")
    argv = [sys.executable, str(Path(__file__).resolve().parent / "stall.py"), "--ms", args.stall_ms,
            "--every-s", args.stall_every_s, "--seed", str(args.stall_seed)]
    argv += ["--log", args.stall_log] if args.stall_log else []
    for name in ["loop", "planner"] if args.stall == "both" else [args.stall]:
        argv += ["--pid", f"{{pid:{name}}}"]
    return procs + [Proc("stall", argv)]


def main(argv: list[str] | None = None) -> int:
    return launch_main("launch/robot.py", parse, lambda a, rec=None: with_stalls(a, build(a, rec)), argv)


if __name__ == "__main__":
    sys.exit(main())
