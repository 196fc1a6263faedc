"""hop-target: publish a target summit height on /hop/target_height and/or a forward speed on
/hop/target_speed (planar boom, forward.enabled), for machines without `ros2`.

    hop-target 0.45            # same as: ros2 topic pub --once /hop/target_height std_msgs/Float64 "{data: 0.45}"
    hop-target --speed 0.5     # /hop/target_speed [m/s]; both at once: hop-target 0.45 --speed 0.5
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
    parser = argparse.ArgumentParser(prog="hop-target", description="publish a target summit height [m] and/or speed")
    parser.add_argument("height_m", type=float, nargs="?", default=None,
                        help="desired summit height above the takeoff point [m]")
    parser.add_argument("--speed", type=float, default=None, help="desired forward speed [m/s] (a planar boom)")
    parser.add_argument("--timeout", type=float, default=MATCH_TIMEOUT_S, help="seconds to wait for the planner")
    args = parser.parse_args(argv)
    sends = [(topic, value, unit) for topic, value, unit in (("/hop/target_height", args.height_m, "m"),
                                                             ("/hop/target_speed", args.speed, "m/s"))
             if value is not None]
    if not sends:
        print("hop-target: give a height, --speed, or both", file=sys.stderr)
        return 2
    if not all(math.isfinite(value) for _, value, _ in sends):
        print("hop-target: the targets must be finite numbers", file=sys.stderr)
        return 2
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import rclpy
    from std_msgs.msg import Float64

    from hop_vmc.ros_common import SETPOINT_QOS

    rclpy.init()
    node = rclpy.create_node("hop_target")
    try:
        pubs = [(node.create_publisher(Float64, topic, SETPOINT_QOS), topic, value) for topic, value, _ in sends]
        deadline = time.monotonic() + args.timeout
        while any(p.get_subscription_count() == 0 for p, _, _ in pubs) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        missing = [topic for p, topic, _ in pubs if p.get_subscription_count() == 0]
        if missing:
            print(f"hop-target: no subscriber on {', '.join(missing)} within {args.timeout} s", file=sys.stderr)
            return 1
        for pub, _, value in pubs:
            pub.publish(Float64(data=value))
        end = time.monotonic() + LINGER_S  # let the reliable samples be acknowledged
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        print("hop-target: sent " + ", ".join(f"{value:.3f} {unit}" for _, value, unit in sends))
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
