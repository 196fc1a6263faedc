"""hop-composed: the loop's nodes (sim or CAN driver, VMC, planner) in one process and one executor.

    hop-composed (--sim-params FILE | --driver-params FILE [--handoff direct|topics]) --robot-params FILE
                 [--no-planner] [--rt-priority N] [-p node:name:=value ...]

Same nodes, topics and parameters as when each runs in its own process; only the transport
changes (one DDS participant, no process switches), which is what lets lockstep run faster than
real time on this 2-core machine, and what takes two process switches out of the robot's loop
(joint state -> VMC -> command back at the driver). launch/sim.py --compose and launch/robot.py
(its default layout, loop: driver and VMC, --no-planner; and --layout composed) use it.

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import argparse
import sys
from typing import Any, Sequence

from hop_vmc.realtime import real_time
from hop_vmc.ros_common import composed_overrides, run


def add_loop_arguments(ap: argparse.ArgumentParser) -> None:
    """--handoff and --rt-priority, here and in launch/robot.py, which passes them on."""
    ap.add_argument("--handoff", choices=("direct", "topics"), default="direct",
                    help="the joint state from the driver or the sim to the VMC and its command back by a "
                         "function call (direct, the default; with the sim also to the planner composed with "
                         "it) or through DDS (topics)")
    ap.add_argument("--rt-priority", type=int, default=0, metavar="N",
                    help="the loop's process at SCHED_FIFO priority N (1-99; needs root, CAP_SYS_NICE or an rtprio "
                         "limit; 0: normal scheduling, the default). Threads made later (the CAN bus's, DDS's) "
                         "inherit it")


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hop-composed", description=__doc__.splitlines()[0])
    plant = ap.add_mutually_exclusive_group(required=True)
    plant.add_argument("--sim-params", help="the simulator's sim.yaml: compose the sim node")
    plant.add_argument("--driver-params", help="the driver's driver.yaml (over --robot-params): compose the CAN driver "
                                               "node")
    ap.add_argument("--robot-params", required=True)
    add_loop_arguments(ap)
    ap.add_argument("--no-planner", action="store_true",
                    help="compose without the planner (it runs in a process of its own, out of the loop's way)")
    ap.add_argument("-p", dest="params", action="append", default=[],
                    help="node:name:=value, node one of sim, driver, vmc, planner")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    if args.rt_priority:
        real_time(args.rt_priority, "hop-composed")

    def make() -> list[Any]:
        from hop_height.node import PlannerNode
        from hop_vmc.node import VmcNode

        common = {"use_global_arguments": False}
        direct = args.handoff == "direct"
        local_sim = bool(args.sim_params) and direct
        planner_here = not args.no_planner

        def overrides(path: str, node: str) -> list[Any]:
            # composed with the sim by function calls: the sim sets their clocks itself (no /clock;
            # the planner's tick, which the sim takes by the call now, still goes to a recorder)
            return [p for p in composed_overrides(path, args.params, node)
                    if not (local_sim and p.name == "use_sim_time")]

        vmc = VmcNode(parameter_overrides=overrides(args.robot_params, "vmc"), joint_states_topic=not direct,
                      **common)
        nodes: list[Any] = [vmc]
        planner = None
        if planner_here:
            planner = PlannerNode(parameter_overrides=overrides(args.robot_params, "planner"),
                                  samples_topic=not local_sim, **common)
            nodes.append(planner)
        if args.driver_params:
            from hop_driver.node import DriverNode

            driver = DriverNode(parameter_overrides=composed_overrides(   # the robot's files, then the driver's
                f"{args.robot_params},{args.driver_params}", args.params, "driver"), **common)
            if direct:
                driver.use_local_controller(vmc.answer)
                vmc.publish_commands_when_listened()
            return nodes + [driver]
        from hop_sim.node import SimNode

        sim = SimNode(parameter_overrides=overrides(args.sim_params, "sim"), **common)
        if local_sim:
            if planner is not None:
                planner.use_local_vmc(vmc.take_local_target)
            sim.use_local_loop(vmc.answer, [planner.take_sample] if planner is not None else [],
                               [n.get_clock() for n in nodes])   # the sim's own clock is the wall's
        return nodes + [sim]

    return run(make, [])


if __name__ == "__main__":
    sys.exit(main())
