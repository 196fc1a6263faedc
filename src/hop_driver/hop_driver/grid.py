"""The driver's cycle on a deadline grid, stepped by the CAN receive thread between its frames.

An rclpy timer at 500 Hz costs the executor's thread about 120 µs of CPU per tick before the
callback runs, and a thread of its own for the cycle costs a wake-up per period and a GIL hand-over
with the receive thread at each sample (measured here: 263 µs of CPU per cycle for a SYNC and the
watchdogs). The receive thread (hop_driver.receiver) waits for its next frame no longer than the
next grid point t0 + k * period and then calls `step`. As rcl's timers do, a step that starts late
but within a period keeps the grid; a step that starts a period or more late skips the points it
missed (counted in `skipped`) instead of running them back to back. Under `--rt-priority` the
receive thread runs at SCHED_FIFO. No ROS here: the node owns the lock that serialises `step` with
its callbacks.
"""

from __future__ import annotations

import threading
from typing import Callable


def due_grid_point(deadline_s: float, started_s: float, period_s: float) -> tuple[float, int]:
    """The grid point a step that starts at `started_s` runs for: its own `deadline_s` when it is
    less than a period late, else the last grid point passed; and how many points it skipped."""
    late = int((started_s - deadline_s) // period_s)
    if late < 1:
        return deadline_s, 0
    return deadline_s + late * period_s, late


class Tick:
    """`step()` every `period_s` from the first `due()` on, until `stop()`. An exception in `step`
    ends the ticking and goes to `on_error` (the node ends the process: drives without SYNC and
    heartbeat stop by themselves)."""

    def __init__(self, period_s: float, step: Callable[[], None], on_error: Callable[[BaseException], None]) -> None:
        if not period_s > 0.0:
            raise ValueError(f"cycle period must be positive, got {period_s}")
        self.period_s = period_s
        self.skipped = 0
        self.late_s = 0.0   # how long after its grid point the step that runs (or ran last) started
        self.deadline_s: float | None = None   # the next grid point (None: the first due() sets it)
        self._step, self._on_error = step, on_error
        self._running = True
        self._busy = threading.RLock()   # held while a step runs: stop() waits for it (not in a step: its own)

    @property
    def running(self) -> bool:
        return self._running

    def wait_s(self, now_s: float) -> float:
        """How long the thread may wait for a frame before the next step is due (0: due now)."""
        if self.deadline_s is None:
            self.deadline_s = now_s
        return max(self.deadline_s - now_s, 0.0)

    def run_due(self, now_s: float) -> None:
        """The step, if its grid point has come (on the thread that ticks)."""
        if not self._running or self.wait_s(now_s) > 0.0:
            return
        assert self.deadline_s is not None
        self.late_s = now_s - self.deadline_s
        self.deadline_s, missed = due_grid_point(self.deadline_s, now_s, self.period_s)
        self.skipped += missed
        with self._busy:
            if not self._running:
                return
            try:
                self._step()
            except BaseException as err:  # noqa: BLE001 - reported, and the ticking ends
                self._running = False
                self._on_error(err)
                return
        self.deadline_s += self.period_s

    def fail(self, err: BaseException) -> None:
        """The thread that ticks ends (its bus failed): no more steps, and `on_error`."""
        if self._running:
            self._running = False
            self._on_error(err)

    def stop(self) -> None:
        """No step after this returns (one in progress on another thread is waited for: not to be
        called under a lock a step takes)."""
        self._running = False
        with self._busy:
            pass
