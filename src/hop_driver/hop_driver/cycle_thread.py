"""The driver's cycle on a thread of its own, on a deadline grid: no executor in its way.

An rclpy timer at 500 Hz costs the executor's thread about 120 µs of CPU per tick before the
callback runs (measured here: a bare 2 ms timer in Jazzy's EventsExecutor, 121 µs per tick; a
thread sleeping to the same grid, 38 µs). This thread calls `step` at t0 + k * period on the
monotonic clock and sleeps in between. As rcl's timers do, a step that starts late but within a
period keeps the grid (the next one follows at its grid point, or at once); a step that starts a
period or more late skips the points it missed (counted in `skipped`) instead of running them
back to back. Threads inherit the process's scheduling: under `--rt-priority` it runs at SCHED_FIFO.
No ROS here: the node (hop_driver.node) owns the lock that serialises `step` with its callbacks.
"""

from __future__ import annotations

import threading
import time
from typing import Callable


def due_grid_point(deadline_s: float, started_s: float, period_s: float) -> tuple[float, int]:
    """The grid point a step that starts at `started_s` runs for: its own `deadline_s` when it is
    less than a period late, else the last grid point passed; and how many points it skipped."""
    late = int((started_s - deadline_s) // period_s)
    if late < 1:
        return deadline_s, 0
    return deadline_s + late * period_s, late


class CycleThread:
    """Calls `step()` every `period_s` on a daemon thread until `stop()`. An exception in `step`
    ends the thread and goes to `on_error` (the node ends the process: drives without SYNC and
    heartbeat stop by themselves)."""

    def __init__(self, period_s: float, step: Callable[[], None], on_error: Callable[[BaseException], None],
                 name: str = "hop-cycle", clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if not period_s > 0.0:
            raise ValueError(f"cycle period must be positive, got {period_s}")
        self.period_s = period_s
        self.skipped = 0
        self._step, self._on_error = step, on_error
        self._clock, self._sleep = clock, sleep
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float = 1.0) -> None:
        """Ends the thread after its current step (not from inside a step)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def _run(self) -> None:
        deadline = self._clock()
        while not self._stop.is_set():
            deadline, missed = due_grid_point(deadline, self._clock(), self.period_s)
            self.skipped += missed
            try:
                self._step()
            except BaseException as err:  # noqa: BLE001 - reported, and the thread ends
                self._on_error(err)
                return
            deadline += self.period_s
            delay = deadline - self._clock()
            if delay > 0.0:
                self._sleep(delay)
