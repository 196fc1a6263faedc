"""Real-time scheduling for a process that keeps a clock: the loop's (hop-composed), the
emulated drives' (hop-emulated-drives), which stand for hardware with its own real time, and the
planner's (planner_node), whose phase changes switch the VMC's gains."""

from __future__ import annotations

import os
import sys


def real_time(priority: int, who: str) -> bool:
    """SCHED_FIFO at `priority` for this thread and the threads it makes from now on; a warning on
    stderr and normal scheduling where the system does not allow it (no root, CAP_SYS_NICE or
    rtprio limit). `who` names the program in the messages."""
    if not 1 <= priority <= 99:
        raise SystemExit(f"{who}: --rt-priority must be 1-99, got {priority}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as err:
        print(f"{who}: cannot run at real-time priority {priority} ({err}); normal scheduling",
              file=sys.stderr, flush=True)
        return False
    print(f"{who}: SCHED_FIFO priority {priority}", file=sys.stderr, flush=True)
    return True


def take_rt_priority(argv: list[str], who: str) -> list[str]:
    """argv without a leading `--rt-priority N` (before --ros-args), and SCHED_FIFO at N if it was
    there: how a ROS node's main() takes the option."""
    if "--rt-priority" not in argv:
        return argv
    i = argv.index("--rt-priority")
    ros = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    if i > ros or i + 1 >= len(argv):
        return argv
    try:
        priority = int(argv[i + 1])
    except ValueError:
        raise SystemExit(f"{who}: --rt-priority takes an integer, got {argv[i + 1]!r}")
    real_time(priority, who)
    return argv[:i] + argv[i + 2:]
