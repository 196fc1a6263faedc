"""hop-target: publish a target summit height on /hop/target_height, for machines without `ros2`.

    hop-target 0.45            # same as: ros2 topic pub --once /hop/target_height std_msgs/Float64 "{data: 0.45}"
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from typing import Sequence

MATCH_TIMEOUT_S = 5.0
LINGER_S = 0.5


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hop-target", description="publish a target summit height [m]")
    parser.add_argument("height_m", type=float, help="desired summit height above the takeoff point [m]")
    parser.add_argument("--timeout", type=float, default=MATCH_TIMEOUT_S, help="seconds to wait for the planner")
    args = parser.parse_args(argv)
    if not math.isfinite(args.height_m):
        print("hop-target: the height must be a finite number", file=sys.stderr)
        return 2
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import rclpy
    from std_msgs.msg import Float64

    from hop_vmc.ros_common import SETPOINT_QOS

    rclpy.init()
    node = rclpy.create_node("hop_target")
    try:
        pub = node.create_publisher(Float64, "/hop/target_height", SETPOINT_QOS)
        deadline = time.monotonic() + args.timeout
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        if pub.get_subscription_count() == 0:
            print(f"hop-target: no subscriber on /hop/target_height within {args.timeout} s", file=sys.stderr)
            return 1
        pub.publish(Float64(data=args.height_m))
        end = time.monotonic() + LINGER_S  # let the reliable sample be acknowledged
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        print(f"hop-target: sent {args.height_m:.3f} m")
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
