"""The tests' helpers: `until` (every wait of the tests: a condition polled with a step between,
within a generous bound), running the launcher so that every process a test starts is stopped, by
PID, also when the test fails (the launcher forwards SIGINT to its nodes; any it reported and left
behind are killed here), a probe node, and a service call that is repeated until answered."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator

REPO = Path(__file__).resolve().parents[1]
PID_LINE = re.compile(r"launcher: started (\S+) \(pid (\d+)\)")


def until(cond: Callable[[], Any], timeout_s: float, step: Callable[[], Any] | None = None,
          alive: Callable[[], bool] | None = None) -> bool:
    """Whether cond() holds within timeout_s: checked, then step() (an executor's spin_once; by
    default a 10 ms sleep), again and again; given `alive`, the wait also ends once alive() is false
    (the process it waits for has ended). cond() is asked once more at the end."""
    deadline = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < deadline and (alive is None or alive()):
        if step is None:
            time.sleep(0.01)
        else:
            step()
    return bool(cond())


class Graph:
    def __init__(self, popen: subprocess.Popen, log: Path) -> None:
        self.popen = popen
        self.log = log

    def output(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def child_pids(self) -> dict[str, int]:
        return {m.group(1): int(m.group(2)) for m in PID_LINE.finditer(self.output())}

    def wait(self, timeout_s: float) -> int:
        return self.popen.wait(timeout=timeout_s)

    def wait_for(self, text: str, timeout_s: float) -> bool:
        return until(lambda: text in self.output(), timeout_s, lambda: time.sleep(0.1),
                     alive=lambda: self.popen.poll() is None)


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie of ours counts as gone
        done, _ = os.waitpid(pid, os.WNOHANG)
        return done == 0
    except ChildProcessError:
        return True


def stop_process(popen: subprocess.Popen | None, sig: int, timeout_s: float) -> None:
    """End a process this test started, by its PID: `sig`, then SIGKILL after timeout_s."""
    if popen is None or popen.poll() is not None:
        return
    popen.send_signal(sig)
    try:
        popen.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        popen.kill()
        popen.wait()


@contextmanager
def launched(script: str, args: list[str], log: Path, env: dict[str, str] | None = None) -> Iterator[Graph]:
    """Run launch/<script> with args; stop it and everything it started afterwards."""
    handle = log.open("w")
    popen = subprocess.Popen([sys.executable, str(REPO / "launch" / script), *args], stdout=handle,
                             stderr=subprocess.STDOUT, env=env or dict(os.environ), start_new_session=True)
    graph = Graph(popen, log)
    try:
        yield graph
    finally:
        stop_process(popen, signal.SIGINT, 30)
        for pid in graph.child_pids().values():
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
        handle.close()


class Probe:
    """An rclpy node of the test's own (own context) on the graph's domain (`domain_id`: another
    than the session's, for a graph launched on it)."""

    def __init__(self, name: str = "probe", domain_id: int | None = None) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String

        from hop_vmc.ros_common import LATCHED_QOS

        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.phases: list[str] = []
        self.node.create_subscription(String, "/hop/phase", lambda m: self.phases.append(m.data), LATCHED_QOS)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def spin_until(self, cond, timeout_s: float, graph: Graph) -> bool:
        """Spin until cond() holds, the graph ends, or timeout_s (a generous bound) passes."""
        return until(cond, timeout_s, lambda: self.executor.spin_once(timeout_sec=0.05),
                     alive=lambda: graph.popen.poll() is None)

    def wait_for_liftoffs(self, count: int, timeout_s: float, graph: Graph) -> bool:
        return self.spin_until(lambda: self.phases.count("liftoff") >= count, timeout_s, graph)

    def close(self) -> None:
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def call_until_answered(client: Any, request: Any, spin: Callable[[], None], timeout_s: float,
                        retry_s: float = 5.0) -> tuple[Any, int]:
    """(response or None, requests sent): a service call that is sent again when no answer comes
    within retry_s. A request sent while DDS still matches the service's endpoints can be lost
    without a trace (beside 3 CPU hogs the driver never got the first ~/reset_fault in 3 of 8 runs)."""
    deadline = time.monotonic() + timeout_s
    attempts = 0
    while time.monotonic() < deadline:
        if not client.service_is_ready():
            spin()
            continue
        future = client.call_async(request)
        attempts += 1
        retry = min(time.monotonic() + retry_s, deadline)
        while not future.done() and time.monotonic() < retry:
            spin()
        if future.done():
            return future.result(), attempts
    return None, attempts
