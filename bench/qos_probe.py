#!/usr/bin/env python3
"""Loss and round trip of /joint_states-sized messages between two processes at 500 Hz, for the
control-loop QoS candidates, measured in the same run:

    .venv/bin/python bench/qos_probe.py [--seconds 10]

A ping process publishes a JointState every 2 ms (wall timer) and an echo process answers each with
a Float64MultiArray carrying its stamp (as the VMC does); ping counts answers and round trips.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

PERIOD_S = 0.002
CANDIDATES = {
    "best_effort_depth1": dict(reliability="BEST_EFFORT", depth=1),
    "reliable_depth1": dict(reliability="RELIABLE", depth=1),
    "reliable_depth10": dict(reliability="RELIABLE", depth=10),
}


def qos(name: str):
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    c = CANDIDATES[name]
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=c["depth"], reliability=getattr(ReliabilityPolicy,
                                                                                             c["reliability"]))


def echo(name: str) -> None:
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from hop_vmc.conversions import current_cmd_to_msg
    from hop_vmc.ros_common import run

    def make():
        node = rclpy.create_node("qos_echo")
        pub = node.create_publisher(Float64MultiArray, "/qos_probe/cmd", qos(name))
        node.create_subscription(JointState, "/qos_probe/state",
                                 lambda m: pub.publish(current_cmd_to_msg([0.0, 0.0], m.header.stamp)), qos(name))
        return node

    run(make, [])  # the nodes' own runner: EventsExecutor, stops on SIGINT/SIGTERM


def ping(name: str, seconds: float) -> dict[str, float]:
    import numpy as np
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from hop_vmc.conversions import current_cmd_from_msg, joint_state_to_msg, time_from_ns

    rclpy.init()
    node = rclpy.create_node("qos_ping")
    pub = node.create_publisher(JointState, "/qos_probe/state", qos(name))
    sent: dict[int, float] = {}
    rtt: list[float] = []

    def on_cmd(msg: Float64MultiArray) -> None:
        _, stamp = current_cmd_from_msg(msg, 2)
        if stamp in sent:
            rtt.append(time.perf_counter() - sent.pop(stamp))

    node.create_subscription(Float64MultiArray, "/qos_probe/cmd", on_cmd, qos(name))
    seq = [0]
    counting = [False]
    total = [0]

    def tick() -> None:
        seq[0] += 1
        if counting[0]:
            sent[seq[0]] = time.perf_counter()
            total[0] += 1
        pub.publish(joint_state_to_msg(time_from_ns(seq[0]), ["j1", "j2"], [0.1, 0.2], [0.0, 0.0], [0.0, 0.0]))

    node.create_timer(PERIOD_S, tick)
    ex = EventsExecutor()
    ex.add_node(node)
    end_warm = time.monotonic() + 3.0  # discovery and warm-up
    while time.monotonic() < end_warm:
        ex.spin_once(timeout_sec=0.01)
    counting[0] = True
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    counting[0] = False
    drain = time.monotonic() + 0.5
    while time.monotonic() < drain:
        ex.spin_once(timeout_sec=0.01)
    r = np.array(rtt) * 1e3
    return {"sent": total[0], "lost_pct": 100.0 * len(sent) / max(total[0], 1),
            "rtt_p50_ms": float(np.percentile(r, 50)) if r.size else float("nan"),
            "rtt_p99_ms": float(np.percentile(r, 99)) if r.size else float("nan"),
            "late_pct": 100.0 * float(np.mean(r > PERIOD_S * 1e3)) if r.size else float("nan")}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--role", choices=("ping", "echo"))
    ap.add_argument("--qos", default="")
    args = ap.parse_args()
    if args.role == "echo":
        echo(args.qos)
        return 0
    if args.role == "ping":
        import json
        print(json.dumps(ping(args.qos, args.seconds)))
        return 0
    import json
    print(f"{'QoS':<20} {'sent':>6} {'lost %':>7} {'rtt p50 ms':>10} {'rtt p99 ms':>10} {'> 2 ms %':>8}")
    for name in CANDIDATES:
        peer = subprocess.Popen([sys.executable, __file__, "--role", "echo", "--qos", name])
        try:
            out = subprocess.run([sys.executable, __file__, "--role", "ping", "--qos", name, "--seconds",
                                  str(args.seconds)],
                                 capture_output=True, text=True, timeout=args.seconds + 60)
        finally:
            peer.send_signal(2)
            try:
                peer.wait(timeout=10)
            except subprocess.TimeoutExpired:
                peer.kill()
                peer.wait()
        r = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"{name:<20} {r['sent']:>6} {r['lost_pct']:>7.2f} {r['rtt_p50_ms']:>10.2f} {r['rtt_p99_ms']:>10.2f} "
              f"{r['late_pct']:>8.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
