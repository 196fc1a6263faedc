#!/usr/bin/env python3
"""The simulated robot: sim, VMC and planner nodes, plus a scenario that commands targets.

    launch/sim.py [--lockstep | --realtime] [--duration S] [--targets 0.5@0,0.3@8] [--grounds 0.48@0,0@3]
                  [--planar [--speeds 0@0,0.5@10]] [--report FILE] [--sim-params FILE] [--robot-params FILE]
                  [--compose | --separate]
                  [--handoff direct|topics]
                  [--record DIR [--record-storage mcap|sqlite3] [--analyze [--animate]]]

Target, ground and speed schedules are value@seconds lists in sim time; entries at 0 s become the
planner's initial target and the simulator's initial ground. --planar puts the trunk on a boom
(sim.planar) and steers the forward speed (forward.enabled). Without --duration it runs until Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from launcher import (  # noqa: E402
    RECORDER_NODE,
    REPO,
    SCENARIO_NODE,
    Proc,
    add_record_arguments,
    composed,
    executable,
    launch_main,
    params_files,
)

CONFIG = REPO / "config"


def parse(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="launch/sim.py", description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", dest="mode", action="store_const", const="lockstep",
                      help="sim time, each step waits for its command (default: sim.yaml's clock_mode)")
    mode.add_argument("--realtime", dest="mode", action="store_const", const="realtime", help="wall clock, 500 Hz")
    ap.add_argument("--duration", type=float, default=0.0, help="sim seconds to run; 0: until Ctrl-C")
    ap.add_argument("--targets", default="", help="target summit heights, value@seconds,... [m]")
    ap.add_argument("--grounds", default="", help="ground heights, value@seconds,... [m]")
    ap.add_argument("--planar", action="store_true", help="the trunk on a planar boom, the forward speed steered")
    ap.add_argument("--speeds", default="", help="forward speeds, value@seconds,... [m/s] (with --planar)")
    ap.add_argument("--report", default="", help="write the per-hop report as JSON here")
    ap.add_argument("--sim-params", default=str(CONFIG / "sim.yaml"), help="the plant (default config/sim.yaml)")
    ap.add_argument("--robot-params", default=str(CONFIG / "robot.yaml"),
                    help="the controller (default config/robot.yaml); base.yaml,overlay.yaml,...: later files win")
    ap.add_argument("--height-map", default="", help="height map file (default config/height_map.yaml)")
    ap.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID for the nodes (default: yours)")
    ap.add_argument("--timeout", type=float, default=None, help="stop everything after this many wall seconds")
    layout = ap.add_mutually_exclusive_group()
    layout.add_argument("--compose", dest="compose", action="store_true", default=True,
                        help="sim, VMC and planner in one process, the default (same nodes, parameters and "
                             "topics; make bench: the fastest lockstep and the only layout within 2 ms at p99)")
    layout.add_argument("--separate", dest="compose", action="store_false",
                        help="each node in its own process")
    ap.add_argument("--handoff", choices=("direct", "topics"), default="direct",
                    help="composed: the joint state to the VMC and the planner and the command back by function "
                         "calls (direct, the default) or through DDS (topics)")
    add_record_arguments(ap)
    return ap.parse_args(argv)


def build(args: argparse.Namespace, recorder: Proc | None = None, scenario: bool = True) -> list[Proc]:
    """The processes of the run; scenario=False: without the scenario (the benchmarks time the loop alone)."""
    from hop_sim.schedule import format_schedule, parse_schedule  # validates the schedules early

    targets, grounds, speeds = parse_schedule(args.targets), parse_schedule(args.grounds), parse_schedule(args.speeds)
    if speeds and not args.planar:
        raise ValueError("--speeds needs --planar (on the vertical rail there is no forward speed)")
    mode = args.mode
    sim_args = ["--ros-args", "--params-file", args.sim_params] + (["-p", "sim.planar:=true"] if args.planar else [])
    if mode:
        sim_args += ["-p", f"sim.clock_mode:={mode}"]
    initial_ground = [v for t, v in grounds if t == 0.0]
    if initial_ground:
        sim_args += ["-p", f"ground.height_m:={initial_ground[-1]}"]
    if mode is None:
        from hop_sim.parameters import SPECS
        from hop_vmc.config import load_parameters
        from hop_vmc.parameters import value_of
        mode = str(value_of(load_parameters(args.sim_params), "sim.clock_mode", SPECS))
    lockstep = mode == "lockstep"
    # the sim holds its start until the scenario (which reports every hop) and the recorder listen:
    # the report and the bag have the run from t = 0
    awaited = ([SCENARIO_NODE] if scenario else []) + ([RECORDER_NODE] if recorder else [])
    if awaited:
        sim_args += ["-p", f"sim.start_after_nodes:={','.join(awaited)}"]
    if recorder is not None and lockstep:   # the recorder joins the lockstep: the bag has every step
        recorder.argv += ["--ros-args", "-p", "record.lockstep:=true"]
        sim_args += ["-p", "sim.lockstep_wait_for_recorder:=true"]
    common = ["--ros-args", *params_files(args.robot_params)]
    if lockstep:
        common += ["-p", "use_sim_time:=true"]
    planner_args = list(common) + ["-p", f"planner.publish_tick:={'true' if lockstep else 'false'}"]
    if args.planar:
        planner_args += ["-p", "forward.enabled:=true"]
    initial_target = [v for t, v in targets if t == 0.0]
    if initial_target:
        planner_args += ["-p", f"planner.initial_target_m:={initial_target[-1]}"]
    if args.height_map:
        planner_args += ["-p", f"planner.height_map_file:={args.height_map}"]
    scenario_args = ["--targets", format_schedule(targets), "--grounds", format_schedule(grounds),
                     "--speeds", format_schedule(speeds), "--duration", str(args.duration)]
    if lockstep:
        scenario_args.append("--sim-time")
    if args.report:
        scenario_args += ["--out", args.report]
    tail = [Proc("scenario", executable("hop_sim", "hop-scenario") + scenario_args, main=True)] if scenario else []
    if args.compose:
        command = executable("hop_sim", "hop-composed") + ["--sim-params", args.sim_params,
                                                          "--robot-params", args.robot_params,
                                                          "--handoff", args.handoff]
        return [composed(command, [("sim", sim_args), ("vmc", common), ("planner", planner_args)]), *tail]
    return [
        Proc("vmc", executable("hop_vmc", "vmc_node") + common),
        Proc("planner", executable("hop_height", "planner_node") + planner_args),
        *tail,
        Proc("sim", executable("hop_sim", "sim_node") + sim_args),
    ]


def main(argv: list[str] | None = None) -> int:
    return launch_main("launch/sim.py", parse, build, argv)


if __name__ == "__main__":
    sys.exit(main())
