"""Real-time scheduling for a process that keeps a clock: the loop's (hop-composed), the
emulated drives' (hop-emulated-drives), which stand for hardware with its own real time, and the
planner's (planner_node), whose phase changes switch the VMC's gains; and the kernel's budget for
such processes (RT throttling), which the launcher checks their CPU against."""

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


#: The kernel's limit on SCHED_FIFO/RR threads: at most runtime of every period on each CPU.
RT_RUNTIME_FILE = "/proc/sys/kernel/sched_rt_runtime_us"
RT_PERIOD_FILE = "/proc/sys/kernel/sched_rt_period_us"


def rt_share_limit(runtime_file: str = RT_RUNTIME_FILE, period_file: str = RT_PERIOD_FILE) -> float | None:
    """The share of each CPU that the kernel lets real-time threads take before it throttles them
    (sched_rt_runtime_us / sched_rt_period_us; 0.95 by default, 1.0 when the runtime is -1, no
    limit); None where the files cannot be read."""
    try:
        runtime_us = int(open(runtime_file).read())
        period_us = int(open(period_file).read())
    except (OSError, ValueError):
        return None
    if runtime_us < 0:
        return 1.0
    return runtime_us / period_us if period_us > 0 else None


def rt_budget_verdict(shares: dict[str, float], limit: float | None, cpus: int, margin: float) -> tuple[bool, str]:
    """Whether real-time processes that took `shares` of one CPU each (name: share) fit what the
    kernel lets them have on `cpus` CPUs with `limit` of each, keeping `margin` of it free (bursts:
    the kernel judges each period, the shares are means over the run); and the sentence that says so."""
    total = sum(shares.values())
    parts = ", ".join(f"{name} {100.0 * share:.0f} %" for name, share in shares.items())
    if limit is None:
        return True, f"real-time processes took {100.0 * total:.0f} % of one CPU ({parts}); the kernel's limit unknown"
    budget = limit * cpus
    fits = total <= (1.0 - margin) * budget and all(share <= (1.0 - margin) * limit for share in shares.values())
    text = (f"real-time processes took {100.0 * total:.0f} % of one CPU ({parts}) of the {100.0 * budget:.0f} % the "
            f"kernel lets them have ({cpus} CPUs x {100.0 * limit:.0f} %, {RT_RUNTIME_FILE})")
    if not fits:
        text += (f": less than {100.0 * margin:.0f} % of it left, the kernel may throttle them (a stall of the "
                 f"loop past the drives' heartbeat check); run fewer of them at real-time priority or free CPUs")
    return fits, text


#: The kernel's CPU accounting: the first line sums every CPU's time by kind, in clock ticks
PROC_STAT = "/proc/stat"
_STEAL_FIELD = 7   # user nice system idle iowait irq softirq steal guest guest_nice


def cpu_ticks(path: str = PROC_STAT) -> tuple[int, ...] | None:
    """The machine's CPU time by kind (the `cpu` line of /proc/stat, clock ticks over all CPUs);
    None where it cannot be read."""
    try:
        with open(path) as fh:
            fields = fh.readline().split()
    except OSError:
        return None
    if len(fields) < 1 + _STEAL_FIELD + 1 or fields[0] != "cpu":
        return None
    return tuple(int(f) for f in fields[1:])


def cpu_shares(before: tuple[int, ...] | None, after: tuple[int, ...] | None) -> dict[str, float] | None:
    """What the CPUs did between two `cpu_ticks`: the shares of their time that were busy (ours or
    anyone's in this machine), idle, and stolen (steal: a virtual machine's CPU that the hypervisor
    gave to another guest; no priority inside the machine gets that time back). guest time is in
    user already (proc(5)) and not counted twice."""
    if before is None or after is None:
        return None
    d = [a - b for a, b in zip(after[:_STEAL_FIELD + 1], before[:_STEAL_FIELD + 1])]
    total = sum(d)
    if total <= 0:
        return None
    idle = d[3] + d[4]
    steal = d[_STEAL_FIELD]
    return {"busy": (total - idle - steal) / total, "idle": idle / total, "steal": steal / total}
