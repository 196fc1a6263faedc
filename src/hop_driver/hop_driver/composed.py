"""hop-robot-composed: the robot's loop (CAN driver, VMC, planner) in one process and one executor.

    hop-robot-composed [--driver-params FILE] [--robot-params FILE] [-p node:name:=value ...]

The same nodes, names, parameters, services and topics as with each in its own process (the
driver is still the lifecycle node `hop_driver`); only the transport changes: the joint state and
its command do not cross process boundaries (make bench: the deadline misses of the 2 ms loop).
launch/robot.py uses it unless --separate.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any, Sequence

from hop_vmc.ros_common import composed_overrides, run


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hop-robot-composed", description=__doc__.splitlines()[0])
    ap.add_argument("--driver-params", required=True)
    ap.add_argument("--robot-params", required=True)
    ap.add_argument("-p", dest="params", action="append", default=[],
                    help="node:name:=value, node one of driver, vmc, planner")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)

    def make() -> list[Any]:
        from hop_driver.node import DriverNode
        from hop_height.node import PlannerNode
        from hop_vmc.node import VmcNode

        common = {"use_global_arguments": False}
        # the VMC first, so that at shutdown its zero currents go out before the driver disables
        return [VmcNode(parameter_overrides=composed_overrides(args.robot_params, args.params, "vmc"), **common),
                PlannerNode(parameter_overrides=composed_overrides(args.robot_params, args.params, "planner"), **common),
                DriverNode(parameter_overrides=composed_overrides(args.driver_params, args.params, "driver"), **common)]

    return run(make, [])


if __name__ == "__main__":
    sys.exit(main())
