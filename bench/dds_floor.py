#!/usr/bin/env python3
"""What any rclpy node pays here for one message between two processes: a publisher of serialized
/joint_states-sized JointStates every 2 ms (wall clock, as the driver publishes) and a subscriber
that takes them raw with the EventsExecutor, depth 50 as the planner, into a callback that does
nothing. CPU per message of each process (every thread: Fast DDS's too) with a reliable reader and
with a best-effort one, alternated in one run, the messages the reader lost (each is numbered),
and the machine's speed (a 1e7-iteration Python loop).
The floor under the planner's and the loop's figures (docs/topics.md, "QoS").

    .venv/bin/python bench/dds_floor.py [--seconds 10] [--rounds 2]
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import subprocess
import sys
import time

PERIOD_S = 0.002
TOPIC = "/bench/floor_joint_states"
WARMUP_S = 3.0
READER_DEPTH = 50     # the planner's queue (hop_vmc.ros_common.SAMPLE_STREAM_QOS)
READERS = ("reliable", "best_effort")
SPEED_LOOP = 10**7
#: each message's number goes in its header's stamp.sec: CDR bytes 4-7, after the encapsulation header
SEQ = struct.Struct("<i")
SEQ_OFFSET = 4


def python_loop_s() -> float:
    """Seconds of a 1e7-iteration Python loop: the machine's speed now (on this 2-core machine
    0.29-6.0 s on one day, 2026-12-22, as the host beneath it was shared)."""
    t0, s = time.perf_counter(), 0
    for i in range(SPEED_LOOP):
        s += i
    return time.perf_counter() - t0


def _node(role: str, reader: str, seconds: float) -> None:
    """One side for `seconds`; prints how many messages it counted after the first WARMUP_S and
    its process's CPU per message over them."""
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = Node(f"bench_floor_{role}")
    start = time.monotonic()
    count, mark = 0, None   # mark: (process CPU, count) when the warm-up ended
    numbers: list[int] = []  # the reader: the numbers it took after the warm-up

    def counted(raw: bytes | None = None) -> None:
        nonlocal count, mark
        count += 1
        if mark is None and time.monotonic() - start >= WARMUP_S:
            mark = (time.process_time(), count)
        if raw is not None and mark is not None:
            numbers.append(SEQ.unpack_from(raw, SEQ_OFFSET)[0])
    if role == "pub":   # the control loop's QoS: reliable, keep last 1 (docs/topics.md)
        pub = node.create_publisher(JointState, TOPIC, QoSProfile(depth=1))
        msg = JointState(name=["joint1", "joint2"], position=[0.1, -0.2], velocity=[0.0, 0.0], effort=[0.0, 0.0])
        raw = bytearray(serialize_message(msg))
        next_t = time.monotonic()
        while time.monotonic() - start < seconds:
            next_t += PERIOD_S
            SEQ.pack_into(raw, SEQ_OFFSET, count)
            pub.publish(bytes(raw))
            counted()
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
    else:
        from rclpy.experimental import EventsExecutor
        reliability = ReliabilityPolicy.RELIABLE if reader == "reliable" else ReliabilityPolicy.BEST_EFFORT
        node.create_subscription(JointState, TOPIC, counted,
                                 QoSProfile(depth=READER_DEPTH, reliability=reliability), raw=True)
        executor = EventsExecutor()
        executor.add_node(node)
        while time.monotonic() - start < seconds:
            executor.spin_once(timeout_sec=0.1)
    taken = count - mark[1] if mark else 0
    cpu_us = (time.process_time() - mark[0]) / max(taken, 1) * 1e6 if mark else float("nan")
    # the reader's losses: numbers missing between the first and the last it took
    lost = numbers[-1] - numbers[0] + 1 - len(set(numbers)) if numbers else 0
    print(json.dumps({"count": taken, "cpu_us": cpu_us, "lost": lost}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def measure(reader: str, seconds: float, env: dict[str, str] | None = None) -> dict[str, float]:
    """µs of CPU per message of the publisher's and the subscriber's process (`reader`: reliable or
    best_effort) over `seconds` after a warm-up; the subscriber starts first and ends last."""
    env = dict(os.environ if env is None else env)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    procs = {role: subprocess.Popen([sys.executable, __file__, "--role", role, "--reader", reader,
                                     "--seconds", str(length)], env=env, stdout=subprocess.PIPE, text=True)
             for role, length in (("sub", WARMUP_S + seconds + 2.0), ("pub", WARMUP_S + seconds))}
    try:
        outs = {role: json.loads(p.communicate(timeout=WARMUP_S + seconds + 60.0)[0].strip().splitlines()[-1])
                for role, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
    return {"publisher_us": outs["pub"]["cpu_us"], "subscriber_us": outs["sub"]["cpu_us"],
            "taken": outs["sub"]["count"], "lost": outs["sub"]["lost"]}


def measure_all(seconds: float, rounds: int, env: dict[str, str] | None = None) -> dict[str, object]:
    """Both readers, alternated, `rounds` each; the Python loop's seconds before and after."""
    loop_before = python_loop_s()
    runs: dict[str, list[dict[str, float]]] = {reader: [] for reader in READERS}
    for _ in range(rounds):
        for reader in READERS:
            runs[reader].append(measure(reader, seconds, env))
    return {"runs": runs, "python_loop_s": [loop_before, python_loop_s()], "seconds": seconds}


def main() -> int:
    ap = argparse.ArgumentParser(prog="bench/dds_floor.py", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--role", choices=("pub", "sub"), help=argparse.SUPPRESS)
    ap.add_argument("--reader", choices=READERS, default="reliable", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.role:
        _node(args.role, args.reader, args.seconds)
        return 0
    r = measure_all(args.seconds, args.rounds)
    for reader, runs in r["runs"].items():
        cells = "; ".join(f"publisher {x['publisher_us']:.0f}, subscriber {x['subscriber_us']:.0f} "
                          f"({x['lost']} of {x['taken']} lost)" for x in runs)
        print(f"{reader} reader, µs of CPU per message: {cells}")
    print(f"a 1e7-iteration Python loop: {r['python_loop_s'][0]:.2f} s before, {r['python_loop_s'][1]:.2f} s after")
    return 0


if __name__ == "__main__":
    sys.exit(main())
