"""hop-composed: the loop's nodes (sim or CAN driver, VMC, planner) in one process and one executor.

    hop-composed (--sim-params FILE | --driver-params FILE) --robot-params FILE [-p node:name:=value ...]

Same nodes, topics and parameters as when each runs in its own process; only the transport
changes (one DDS participant, no process switches), which is what lets lockstep run faster than
real time on this 2-core machine, and what takes two process switches out of the robot's loop
(joint state -> VMC -> command back at the driver). launch/sim.py --compose and launch/robot.py
--compose use it.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any, Sequence

from hop_vmc.ros_common import composed_overrides, run

NODES = ("sim", "driver", "vmc", "planner")


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hop-composed", description=__doc__.splitlines()[0])
    plant = ap.add_mutually_exclusive_group(required=True)
    plant.add_argument("--sim-params", help="the simulator's sim.yaml: compose the sim node")
    plant.add_argument("--driver-params", help="the driver's driver.yaml: compose the CAN driver node")
    ap.add_argument("--robot-params", required=True)
    ap.add_argument("-p", dest="params", action="append", default=[],
                    help="node:name:=value, node one of sim, driver, vmc, planner")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)

    def make() -> list[Any]:
        from hop_height.node import PlannerNode
        from hop_vmc.node import VmcNode

        common = {"use_global_arguments": False}
        nodes = [VmcNode(parameter_overrides=composed_overrides(args.robot_params, args.params, "vmc"), **common),
                 PlannerNode(parameter_overrides=composed_overrides(args.robot_params, args.params, "planner"), **common)]
        if args.driver_params:
            from hop_driver.node import DriverNode

            return nodes + [DriverNode(parameter_overrides=composed_overrides(args.driver_params, args.params, "driver"),
                                       **common)]
        from hop_sim.node import SimNode

        return nodes + [SimNode(parameter_overrides=composed_overrides(args.sim_params, args.params, "sim"), **common)]

    return run(make, [])


if __name__ == "__main__":
    sys.exit(main())
